/* pfx: the planning step around the CasADi-generated functions (template of nmpc.codegen).
 * The same solve as the Python sqp solver: validate, pack the parameters, start from the warm plan
 * or straight flight, scale the cost, re-simulate, iterate the SQP, project onto the bounds. */
#if defined(__unix__) || defined(__APPLE__)
#define _POSIX_C_SOURCE 199309L /* clock_gettime, for the batch's solve times */
#endif
#include "pfx.h"

#include <math.h>
#include <string.h>
#include <time.h>

#include "pfx_casadi.h"

#define NUAV PFX_N_UAV
#define NH PFX_HORIZON
#define NPLAN (NUAV * NH * 2)
#define NXROLL (PFX_NX * NUAV * (NH + 1))
#define MAX2(a, b) ((a) > (b) ? (a) : (b))
#define MAX4(a, b, c, d) MAX2(MAX2(a, b), MAX2(c, d))
#if PFX_NS > 0
#define SOFT(x) x
#else
#define SOFT(x) 0
#endif
#if PFX_LIFTED
#define LIFTED(x) x
#else
#define LIFTED(x) 0
#endif
#define SZ_ARG \
  MAX4(pfx_step_SZ_ARG, pfx_kkt_SZ_ARG, pfx_cost_grad_SZ_ARG, MAX2(pfx_rollout_SZ_ARG, MAX2(pfx_constraint_violation_SZ_ARG, MAX2(SOFT(pfx_soft_SZ_ARG), LIFTED(pfx_lifted_start_SZ_ARG)))))
#define SZ_RES \
  MAX4(pfx_step_SZ_RES, pfx_kkt_SZ_RES, pfx_cost_grad_SZ_RES, MAX2(pfx_rollout_SZ_RES, MAX2(pfx_constraint_violation_SZ_RES, MAX2(SOFT(pfx_soft_SZ_RES), LIFTED(pfx_lifted_start_SZ_RES)))))
#define SZ_IW \
  MAX4(pfx_step_SZ_IW, pfx_kkt_SZ_IW, pfx_cost_grad_SZ_IW, MAX2(pfx_rollout_SZ_IW, MAX2(pfx_constraint_violation_SZ_IW, MAX2(SOFT(pfx_soft_SZ_IW), LIFTED(pfx_lifted_start_SZ_IW)))))
#define SZ_W \
  MAX4(pfx_step_SZ_W, pfx_kkt_SZ_W, pfx_cost_grad_SZ_W, MAX2(pfx_rollout_SZ_W, MAX2(pfx_constraint_violation_SZ_W, MAX2(SOFT(pfx_soft_SZ_W), LIFTED(pfx_lifted_start_SZ_W)))))

struct pfx_work {
  double p[PFX_NP];
  double w[PFX_NW], w_new[PFX_NW], lam_x[PFX_NW], lam_g[PFX_NG], lam_x_new[PFX_NW], lam_g_new[PFX_NG];
  double g[PFX_NG], soft[PFX_NS * NH + 1];
  double U[NPLAN], grad[NPLAN], X[NXROLL];
  double lam_x_prev[PFX_NW], lam_g_prev[PFX_NG], scale_prev;
  double max_seconds; /* the time budget of a solve (pfx_set_budget), 0: none */
  double violation;   /* the last solve's final violation (pfx_last_violation) */
  int have_duals, mem, max_iter;
  const casadi_real *arg[SZ_ARG];
  casadi_real *res[SZ_RES];
  casadi_int iw[SZ_IW];
  casadi_real cw[SZ_W];
};

size_t pfx_work_size(void) { return sizeof(struct pfx_work); }

int pfx_init(void *work) {
  struct pfx_work *m = (struct pfx_work *)work;
  memset(m, 0, sizeof *m);
  m->max_iter = PFX_SQP_MAX_ITER;
  m->violation = NAN;
  m->mem = pfx_step_checkout();
  return m->mem < 0 ? -1 : 0;
}

int pfx_set_budget(void *work, int max_iter, double max_seconds) {
  struct pfx_work *m = (struct pfx_work *)work;
  if (!m || max_iter < 0 || !(max_seconds >= 0.0) || isinf(max_seconds)) return PFX_BAD_INPUT;
  m->max_iter = max_iter;
  m->max_seconds = max_seconds;
  return 0;
}

double pfx_last_violation(const void *work) {
  return work ? ((const struct pfx_work *)work)->violation : NAN;
}

static double now(void);

void pfx_release(void *work) {
  struct pfx_work *m = (struct pfx_work *)work;
  if (m->mem >= 0) pfx_step_release(m->mem);
  m->mem = -1;
}

static int all_finite(const double *x, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

/* Cholesky test of the symmetric n x n matrix A (column-major), on a copy. */
static int positive_definite(const double *A, int n) {
  double L[PFX_NT * PFX_NT];
  memcpy(L, A, sizeof(double) * n * n);
  for (int j = 0; j < n; ++j) {
    double d = L[j + n * j];
    for (int k = 0; k < j; ++k) d -= L[j + n * k] * L[j + n * k];
    if (!(d > 0.0)) return 0;
    d = sqrt(d);
    L[j + n * j] = d;
    for (int i = j + 1; i < n; ++i) {
      double s = L[i + n * j];
      for (int k = 0; k < j; ++k) s -= L[i + n * k] * L[j + n * k];
      L[i + n * j] = s / d;
    }
  }
  return 1;
}

int pfx_covariance_from_information(const double *Y, double *P) {
  double L[36];
  memset(P, 0, sizeof(double) * 36);
  if (!all_finite(Y, 36)) return PFX_BAD_INPUT;
  for (int j = 0; j < 6; ++j) /* lower Cholesky factor of the symmetrised Y, L L' = Y */
    for (int i = j; i < 6; ++i) {
      double s = 0.5 * (Y[6 * i + j] + Y[6 * j + i]);
      for (int k = 0; k < j; ++k) s -= L[6 * i + k] * L[6 * j + k];
      if (i == j) {
        if (!(s > 0.0)) return PFX_BAD_INPUT;
        L[6 * j + j] = sqrt(s);
      } else {
        L[6 * i + j] = s / L[6 * j + j];
      }
    }
  for (int c = 0; c < 6; ++c) { /* column c of Y^-1: solve L z = e_c, then L' x = z */
    double z[6];
    for (int i = 0; i < 6; ++i) {
      double s = i == c ? 1.0 : 0.0;
      for (int k = 0; k < i; ++k) s -= L[6 * i + k] * z[k];
      z[i] = s / L[6 * i + i];
    }
    for (int i = 5; i >= 0; --i) {
      double s = z[i];
      for (int k = i + 1; k < 6; ++k) s -= L[6 * k + i] * P[6 * k + c];
      P[6 * i + c] = s / L[6 * i + i];
    }
  }
  return 0;
}

static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

static void straight(double *plan) {
  for (int i = 0; i < NUAV * NH; ++i) {
    plan[2 * i] = PFX_V0;
    plan[2 * i + 1] = 0.0;
  }
}

static void project(double *plan) {
  for (int i = 0; i < NUAV * NH; ++i)
    for (int c = 0; c < 2; ++c)
      plan[2 * i + c] = clip(plan[2 * i + c], pfx_u_center[c] - pfx_u_half[c], pfx_u_center[c] + pfx_u_half[c]);
}

static int call(int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int),
                struct pfx_work *m, int mem) {
  return f(m->arg, m->res, m->iw, m->cw, mem);
}

/* J and dJ/dU of the plan U (the problem cost). */
static int cost_grad(struct pfx_work *m, const double *U, double *J, double *grad) {
  m->arg[0] = U;
  m->arg[1] = m->p;
  m->res[0] = J;
  m->res[1] = grad;
  return call(pfx_cost_grad, m, 0);
}

/* The largest constraint violation of the iterate w: dynamics defects and soft rows below zero
 * (scaled), the control box (in bound units); INFINITY when it cannot be evaluated. */
static double final_violation(struct pfx_work *m) {
  double v = INFINITY;
  m->arg[0] = m->w;
  m->arg[1] = m->p;
  m->res[0] = &v;
  if (call(pfx_constraint_violation, m, 0) || !isfinite(v)) v = INFINITY;
  return v;
}

static int kkt(struct pfx_work *m, double *du, double *pr) {
  m->arg[0] = m->w;
  m->arg[1] = m->p;
  m->arg[2] = m->lam_x;
  m->arg[3] = m->lam_g;
  m->res[0] = du;
  m->res[1] = pr;
  return call(pfx_kkt, m, 0);
}

static void outputs(const double *plan, double J, int it, double *u0, double *plan_out, double *cost,
                    int *iterations) {
  if (plan_out) memcpy(plan_out, plan, sizeof(double) * NPLAN);
  if (u0)
    for (int j = 0; j < NUAV; ++j) {
      u0[2 * j] = plan[j * NH * 2];
      u0[2 * j + 1] = plan[j * NH * 2 + 1];
    }
  if (cost) *cost = J;
  if (iterations) *iterations = it;
}

/* Pack the parameters of a valid snapshot; 0 if the inputs are valid. */
static int pack(struct pfx_work *m, const double *uav_states, const double *target_mean,
                const double *target_cov, const double *meas_cov) {
  const int nt = PFX_NT;
  if (!all_finite(uav_states, NUAV * PFX_NX) || !all_finite(target_mean, 6) || !all_finite(target_cov, 36))
    return 1;
  for (int j = 0; j < NUAV; ++j)
    for (int s = 0; s < PFX_NX; ++s) m->p[PFX_P_X_INIT_OFFSET + PFX_NX * j + s] = uav_states[PFX_NX * j + s];
  for (int r = 0; r < nt; ++r) {
    m->p[PFX_P_TARGET_MEAN_OFFSET + r] = target_mean[pfx_target_index[r]];
    for (int c = 0; c < nt; ++c) {
      int a = pfx_target_index[r], b = pfx_target_index[c];
      m->p[PFX_P_TARGET_COV_OFFSET + r + nt * c] = 0.5 * (target_cov[6 * a + b] + target_cov[6 * b + a]);
    }
  }
  if (!positive_definite(m->p + PFX_P_TARGET_COV_OFFSET, nt)) return 1;
#if PFX_LOCALISATION
  if (!meas_cov || !all_finite(meas_cov, 4 * NUAV)) return 1;
  for (int i = 0; i < NUAV; ++i) {
    const double *R = meas_cov + 4 * i;
    double off = 0.5 * (R[1] + R[2]);
    if (!(R[0] > 0.0 && R[0] * R[3] - off * off > 0.0)) return 1;
    m->p[PFX_P_MEAS_COV_OFFSET + 4 * i + 0] = R[0];
    m->p[PFX_P_MEAS_COV_OFFSET + 4 * i + 1] = off;
    m->p[PFX_P_MEAS_COV_OFFSET + 4 * i + 2] = off;
    m->p[PFX_P_MEAS_COV_OFFSET + 4 * i + 3] = R[3];
  }
#else
  (void)meas_cov;
#endif
  m->p[PFX_P_COST_SCALE_OFFSET] = 1.0;
  m->p[PFX_P_COST_OFFSET_OFFSET] = 0.0;
  return 0;
}

int pfx_solve(void *work, const double *uav_states, const double *target_mean, const double *target_cov,
              const double *warm_plan, const double *meas_cov, double *u0, double *plan, double *cost,
              int *iterations) {
  struct pfx_work *m = (struct pfx_work *)work;
  double J0, J, du, pr, scale = 1.0, t_start = now();
  int status = PFX_FAILED, it = 0, warm = 0;

  if (m->mem < 0 || !uav_states || !target_mean || !target_cov ||
      pack(m, uav_states, target_mean, target_cov, meas_cov)) { /* also: a released workspace */
    straight(m->U);
    outputs(m->U, 0.0, 0, u0, plan, cost, iterations);
    m->have_duals = 0;
    m->violation = NAN;
    return PFX_BAD_INPUT;
  }
  /* start: the warm plan projected onto the bounds, else straight flight */
  if (warm_plan && all_finite(warm_plan, NPLAN)) {
    memcpy(m->U, warm_plan, sizeof(double) * NPLAN);
    project(m->U);
    warm = 1;
  } else {
    straight(m->U);
  }
  /* scale (J - J0) so that it changes by O(1) over the box (SingleShooting.scaling) */
  if (cost_grad(m, m->U, &J0, m->grad)) J0 = NAN;
  {
    double gmax = 0.0;
    for (int i = 0; i < NPLAN; ++i) gmax = fmax(gmax, fabs(m->grad[i] * pfx_u_half[i % 2]));
    if (isfinite(J0) && isfinite(gmax)) scale = 1.0 / fmax(gmax, 1e-12 * fmax(1.0, fabs(J0)));
  }
  m->p[PFX_P_COST_SCALE_OFFSET] = scale;
  m->p[PFX_P_COST_OFFSET_OFFSET] = isfinite(J0) ? J0 : 0.0;
  /* the start's rollout and the smallest feasible slacks (MultipleShooting.initial_guess) */
  m->arg[0] = m->U;
  m->arg[1] = m->p;
  m->res[0] = m->X;
  call(pfx_rollout, m, 0);
  memset(m->w, 0, sizeof m->w);
  for (int j = 0; j < NUAV; ++j) {
    const double *x0 = m->X + PFX_NX * (NH + 1) * j;
    double ref[PFX_NX] = {x0[0], x0[1], x0[2], PFX_V0, 0.0};
    for (int k = 0; k < NH; ++k) {
      for (int c = 0; c < 2; ++c)
        m->w[pfx_iu[(j * NH + k) * 2 + c]] = (m->U[(j * NH + k) * 2 + c] - pfx_u_center[c]) / pfx_u_half[c];
      for (int s = 0; s < PFX_NX; ++s)
        m->w[pfx_ix[(j * NH + k) * PFX_NX + s]] = (x0[PFX_NX * (k + 1) + s] - ref[s]) / pfx_state_scale[s];
    }
  }
#if PFX_LIFTED /* the information of the recursion along the start (and the rate term's previous controls) */
  m->arg[0] = m->w;
  m->arg[1] = m->p;
  m->res[0] = m->w_new;
  call(pfx_lifted_start, m, 0);
  memcpy(m->w, m->w_new, sizeof m->w);
#endif
#if PFX_NS > 0
  m->arg[0] = m->w;
  m->arg[1] = m->p;
  m->res[0] = m->soft;
  call(pfx_soft, m, 0);
  for (int i = 0; i < PFX_NS * NH; ++i) m->w[pfx_is[i]] = fmax(0.0, -m->soft[i]);
#endif
  /* multipliers: the previous converged solve's, rescaled, with a warm plan; else zero */
  if (warm && m->have_duals) {
    double ratio = scale / m->scale_prev;
    for (int i = 0; i < PFX_NW; ++i) m->lam_x[i] = m->lam_x_prev[i] * ratio;
    for (int i = 0; i < PFX_NG; ++i) m->lam_g[i] = m->lam_g_prev[i] * ratio;
  } else {
    memset(m->lam_x, 0, sizeof m->lam_x);
    memset(m->lam_g, 0, sizeof m->lam_g);
  }
  /* SQP iterations, one generated sqpmethod iteration each, with the Python solver's stopping test */
  for (;;) {
    double f, dx = 0.0;
    if (kkt(m, &du, &pr) || !isfinite(du) || !isfinite(pr)) {
      status = PFX_FAILED;
      break;
    }
    if (pr < PFX_SQP_TOL_PR && du < PFX_SQP_TOL_DU) {
      status = PFX_CONVERGED;
      break;
    }
    if (it >= m->max_iter) { /* as sqpmethod: the limit is max_iter, whatever the residuals */
      status = PFX_MAX_ITER;
      break;
    }
    if (m->max_seconds > 0.0 && now() - t_start >= m->max_seconds) { /* checked before each iteration */
      status = PFX_MAX_TIME;
      break;
    }
    m->arg[0] = m->w;
    m->arg[1] = m->p;
    m->arg[2] = pfx_lbx;
    m->arg[3] = pfx_ubx;
    m->arg[4] = pfx_lbg;
    m->arg[5] = pfx_ubg;
    m->arg[6] = m->lam_x;
    m->arg[7] = m->lam_g;
    m->res[0] = m->w_new;
    m->res[1] = &f;
    m->res[2] = m->g;
    m->res[3] = m->lam_x_new;
    m->res[4] = m->lam_g_new;
    m->res[5] = 0;
    if (call(pfx_step, m, m->mem) || !all_finite(m->w_new, PFX_NW) || !all_finite(m->lam_g_new, PFX_NG)) {
      status = PFX_FAILED;
      break;
    }
    for (int i = 0; i < PFX_NW; ++i) dx = fmax(dx, fabs(m->w_new[i] - m->w[i]));
    memcpy(m->w, m->w_new, sizeof m->w);
    memcpy(m->lam_x, m->lam_x_new, sizeof m->lam_x);
    memcpy(m->lam_g, m->lam_g_new, sizeof m->lam_g);
    ++it;
    if (dx <= 1e-10) { /* a vanishing step: converged if (nearly) a KKT point */
      if (kkt(m, &du, &pr)) du = pr = INFINITY;
      status = (pr <= PFX_SQP_ACCEPTABLE_PR && du <= PFX_SQP_ACCEPTABLE_DU) ? PFX_CONVERGED : PFX_FAILED;
      break;
    }
  }
  m->violation = status == PFX_FAILED ? NAN : final_violation(m); /* of the iterate, before projection */
  if (status != PFX_FAILED) { /* the iterate's controls, projected onto the bounds */
    for (int j = 0; j < NUAV; ++j)
      for (int k = 0; k < NH; ++k)
        for (int c = 0; c < 2; ++c)
          m->U[(j * NH + k) * 2 + c] = pfx_u_center[c] + pfx_u_half[c] * m->w[pfx_iu[(j * NH + k) * 2 + c]];
    project(m->U);
  } else if (!warm) {
    straight(m->U);
  } else {
    memcpy(m->U, warm_plan, sizeof(double) * NPLAN);
    project(m->U);
  }
  if (cost_grad(m, m->U, &J, m->grad) || !isfinite(J)) {
    status = PFX_FAILED;
    m->violation = NAN;
    J = 0.0;
  }
  /* a converged solve's multipliers; with PFX_WARM_AFTER_MAX_ITER also the last iterate's at the
   * iteration or time budget (real-time iterations, one or two SQP iterations per step, carry them over) */
  m->have_duals =
      status == PFX_CONVERGED || (PFX_WARM_AFTER_MAX_ITER && (status == PFX_MAX_ITER || status == PFX_MAX_TIME));
  if (m->have_duals) {
    memcpy(m->lam_x_prev, m->lam_x, sizeof m->lam_x);
    memcpy(m->lam_g_prev, m->lam_g, sizeof m->lam_g);
    m->scale_prev = scale;
  }
  outputs(m->U, J, it, u0, plan, cost, iterations);
  return status;
}

/* Seconds on a monotonic clock (POSIX), else processor time. */
static double now(void) {
#if defined(CLOCK_MONOTONIC)
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
#else
  return (double)clock() / CLOCKS_PER_SEC;
#endif
}

static struct pfx_work *nth(void *works, int r) { return (struct pfx_work *)works + r; }

int pfx_init_batch(void *works, int count) {
  if (count < 1 || pfx_init(works)) return -1;
  for (int r = 1; r < count; ++r) {
    memset(nth(works, r), 0, sizeof(struct pfx_work));
    nth(works, r)->max_iter = PFX_SQP_MAX_ITER;
    nth(works, r)->mem = nth(works, 0)->mem; /* one solver memory for the batch's one thread */
  }
  return 0;
}

/* Only this releases a batch: its workspaces share the first one's solver memory. */
void pfx_release_batch(void *works, int count) {
  if (!works || count < 1) return; /* never initialised (pfx_init_batch refused count < 1) */
  pfx_release(works);
  for (int r = 1; r < count; ++r) nth(works, r)->mem = -1;
}

int pfx_solve_batch(void *works, int count, const double *uav_states, const double *target_mean,
                    const double *target_cov, const double *warm_plan, const double *meas_cov, double *u0,
                    double *plan, double *cost, int *iterations, int *status, double *seconds) {
  int converged = 0;
  if (count < 1 || !u0 || !plan || !cost || !iterations || !status) return -1;
  for (int r = 0; r < count; ++r) {
    double t0 = seconds ? now() : 0.0;
    status[r] = pfx_solve(nth(works, r), uav_states ? uav_states + r * NUAV * PFX_NX : NULL,
                          target_mean ? target_mean + 6 * r : NULL, target_cov ? target_cov + 36 * r : NULL,
                          warm_plan ? warm_plan + r * NPLAN : NULL, meas_cov ? meas_cov + 4 * NUAV * r : NULL,
                          u0 + 2 * NUAV * r, plan + r * NPLAN, cost + r, iterations + r);
    converged += status[r] == PFX_CONVERGED;
    if (seconds) seconds[r] = now() - t0;
  }
  return converged;
}

/* Example: solve the planning instances of a text file with the generated planner pfx, one per
 * line, and print each result and its solve time.
 *
 *   usage: ./example INSTANCES [--plan]
 *
 * An instance is one line of whitespace-separated numbers ('#' starts a comment line):
 *   uav_states [PFX_N_UAV][5]  target_mean [6]  target_cov [6][6]  warm (0 or 1)
 *   warm_plan [PFX_N_UAV][PFX_HORIZON][2] (only when warm is 1)
 *   meas_cov [PFX_N_UAV][2][2] (only when PFX_LOCALISATION is 1)
 * (nmpc.codegen.write_instances writes this format.) For each instance one line is printed:
 *   status=NAME iterations=K cost=J time_us=T u0=u_v,u_omega;...  [plan=v,...] */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "pfx.h"

#define NPLAN (PFX_N_UAV * PFX_HORIZON * 2)
#define MAXLINE 1048576

static const char *status_name(int s) {
  switch (s) {
    case PFX_CONVERGED: return "converged";
    case PFX_MAX_ITER: return "max_iter";
    case PFX_MAX_TIME: return "max_time";
    case PFX_FAILED: return "failed";
    default: return "bad_input";
  }
}

/* Read n numbers from *s; 0 on success. */
static int numbers(char **s, double *out, int n) {
  for (int i = 0; i < n; ++i) {
    char *end;
    out[i] = strtod(*s, &end);
    if (end == *s) return 1;
    *s = end;
  }
  return 0;
}

int main(int argc, char **argv) {
  static char line[MAXLINE];
  double states[PFX_N_UAV * 5], mean[6], cov[36], warm_plan[NPLAN], meas[PFX_N_UAV * 4 + 1];
  double u0[PFX_N_UAV * 2], plan[NPLAN], cost, warm;
  int iterations, print_plan = argc > 2 && strcmp(argv[2], "--plan") == 0, n = 0;
  if (argc < 2) {
    fprintf(stderr, "usage: %s INSTANCES [--plan]\n", argv[0]);
    return 2;
  }
  FILE *f = fopen(argv[1], "r");
  if (!f) {
    perror(argv[1]);
    return 2;
  }
  void *work = malloc(pfx_work_size()); /* once, before any solve */
  if (!work || pfx_init(work) != 0) {
    fprintf(stderr, "no workspace\n");
    return 2;
  }
  while (fgets(line, sizeof line, f)) {
    char *s = line;
    while (*s == ' ' || *s == '\t') ++s;
    if (*s == '#' || *s == '\n' || *s == '\0') continue;
    ++n;
    if (numbers(&s, states, PFX_N_UAV * 5) || numbers(&s, mean, 6) || numbers(&s, cov, 36) ||
        numbers(&s, &warm, 1) || (warm != 0.0 && numbers(&s, warm_plan, NPLAN)) ||
        (PFX_LOCALISATION && numbers(&s, meas, PFX_N_UAV * 4))) {
      fprintf(stderr, "instance %d: malformed line\n", n);
      return 2;
    }
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    int status = pfx_solve(work, states, mean, cov, warm != 0.0 ? warm_plan : NULL,
                           PFX_LOCALISATION ? meas : NULL, u0, plan, &cost, &iterations);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double us = 1e6 * (double)(t1.tv_sec - t0.tv_sec) + 1e-3 * (double)(t1.tv_nsec - t0.tv_nsec);
    printf("status=%s iterations=%d cost=%.17g time_us=%.1f u0=", status_name(status), iterations, cost, us);
    for (int j = 0; j < PFX_N_UAV; ++j) printf("%s%.17g,%.17g", j ? ";" : "", u0[2 * j], u0[2 * j + 1]);
    if (print_plan) {
      printf(" plan=");
      for (int i = 0; i < NPLAN; ++i) printf("%s%.17g", i ? "," : "", plan[i]);
    }
    printf("\n");
  }
  fclose(f);
  pfx_release(work);
  free(work);
  return 0;
}

"""Receding-horizon observation planning (NMPC) for the UAVs (paper eq. 1-4 and section 4; docs/nmpc.md).

* :mod:`nmpc.uav` — the UAV model (CasADi and numpy from one definition, Euler or RK4);
* :mod:`nmpc.problem` — :class:`~nmpc.problem.PlannerConfig`, :class:`~nmpc.problem.Snapshot` and the
  parametric :class:`~nmpc.problem.Problem` (cost from :mod:`estimation.fim`, never re-derived);
* :mod:`nmpc.parameters` — the parameter vector's public layout (:class:`~nmpc.parameters.ParameterLayout`);
* :mod:`nmpc.single_shooting` — the single-shooting transcription: the cost every solver reports,
  minimised by ``gradient`` and ``gradient-scaled``;
* :mod:`nmpc.shooting` — its sibling, the multiple-shooting transcription shared by ``ipopt`` and ``sqp``;
* :mod:`nmpc.costate` — the costate recursion of the paper's gradient (corrected);
* :mod:`nmpc.solvers` — ``ipopt``, ``gradient``, ``gradient-scaled``, ``sqp`` behind one protocol
  (:mod:`nmpc.solution`), distributed mode (:mod:`nmpc.solvers.distributed`: each UAV in turn with
  the others' plans fixed), and :func:`~nmpc.solvers.make_solver`;
* :mod:`nmpc.controller` — receding-horizon stepping with warm start, shift and safe fallback;
* :mod:`nmpc.jit` — optional compiled NLP functions cached on disk.

``nmpc`` imports ``estimation`` and never ``scenarios``.
"""

controller:
  iterations_per_step: 3
  solver: {tolerance: 1e-7, hessian: gauss_newton, time_budget_us: 900, ipopt_fallback: false, state_limit: 1e5, qp_factorization: dense}

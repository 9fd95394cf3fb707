"""Per-frame total-body model fitting (the paper's §5); docs/fit.md has the details.

Public API:

- ``KeypointModel(body_model)`` (:mod:`.model`): the body model's keypoint groups stacked
  (``slices``), ``evaluate(params, layout) -> ModelKeypoints`` (points (K, 3) and their
  Jacobian (K, 3, N)), ``keypoints(params)``, ``joints(params)``.
- ``Measurements`` / ``from_detect(record)`` (:mod:`.measurements`): one frame's 2D
  keypoints and POFs by group; ``DETECT_FIELDS`` lists the detect fields read.
- ``fit_measurements(model, meas, intrinsics, image_size, phi, settings, previous=None,
  free_shape=False, previous_cost=None) -> (FrameFit, FrameProblem, warm)`` (:mod:`.frame`):
  one frame, cold or warm-started, with ``FitSettings`` (projection, upper_body, weights).
- ``build_problem(meas, intrinsics, priors, image_size, projection_mode, weights,
  upper_body)`` and ``frame_residuals(problem, mk, layout, params, ..., include=None)``
  (:mod:`.objective`): the objective's named terms; the terms themselves (2D keypoints,
  POF, prior, regularisers, each returning a ``Residual``) are in :mod:`.terms`.
- ``default_stages``, ``fit_frame``, ``solve_stage(problem, model, params, layout, spec)``,
  ``summarise`` (:mod:`.solver`); term names: ``Term`` (:mod:`.names`).
- ``lm.solve(residuals, x0, LMOptions(max_nfev, xtol, ftol, jacobian, method)) -> LMResult``
  (:mod:`.lm`): the one Levenberg-Marquardt helper (MINPACK's algorithm with Cholesky
  steps, or scipy's MINPACK itself; each point evaluated once) under every solve.
- ``estimate_shape`` (:mod:`.shape`), ``prepare_shape`` (:mod:`.sequence`),
  ``read_shape`` / ``write_shape`` / ``FitStage`` / ``frame_record`` (:mod:`.stage`).
- ``synthetic_measurements(model, params, intrinsics, rng, noise_px, noise_deg, drop)``
  (:mod:`.synthetic`): measurements made from the model, for tests and benchmarks.
"""

"""The parts of the keyframe NLP; the public entry points are in :mod:`psp_opt.optim.keyframe_nlp`.

:mod:`.options` (options, constants, value types; no CasADi), :mod:`.closed_forms` (orbits,
times, recoverability), :mod:`.variables` (decision variables, parameters, problem data),
:mod:`.constraints` (named constraint groups), :mod:`.objective`, :mod:`.problem` (the
:class:`~psp_opt.optim.keyframe.problem.KeyframeNlp` built once, its solve) and
:mod:`.warm_start` (warm starts, designs to planner steps).
"""

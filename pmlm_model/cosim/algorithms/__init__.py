"""The co-simulation algorithms, one module per family as users call them.

    fixed_step.py       gauss-seidel, jacobi
    adaptive.py         adaptive (error-controlled steps with rollback)
    implicit.py         implicit, implicit2 (iterated, second-order coupling)
    model_exchange.py   model-exchange (Model Exchange FMUs under one stiff solver)
    registry.py         the algorithms by name: the one registry CLI, campaigns and
                        master read

May import: scenario, fmi, engine (and pmlm_model.fmus).
"""

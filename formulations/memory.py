def check_memory(problem, formulation, solver):
    return None

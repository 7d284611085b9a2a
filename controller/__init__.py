"""WBC Studio controller: the operational-space whole-body controller of Lee et al. (IEEE Access 2021).

The paper's equation numbers are quoted in the docstrings of the modules that implement them.
"""

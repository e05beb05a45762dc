"""The paper's Sec. 4-5 reproduced: the Monte Carlo, convergence and position experiments
(:mod:`beetlecal.paper.experiments`, also importable as ``beetlecal.experiments``) and the static
strapdown navigation (:mod:`beetlecal.paper.navigation`)."""

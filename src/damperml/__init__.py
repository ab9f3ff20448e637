"""damperml: grade primary-suspension damper condition from coach accelerations.

Modules, one per concept: :mod:`track` (layout and irregularities), :mod:`quarter_wagon`
(the 1-DOF model of section 3), :mod:`vehicle` (the benchmark coach), :mod:`simulation`
(time integration over a track), :mod:`channels` (the 36 measured signals),
:mod:`scenarios` (damper faults Sc1-Sc8 and condition categories), :mod:`features`
(binned Welch PSDs), :mod:`data` (dataset versions), :mod:`models`, :mod:`scoring`,
:mod:`tracking` (MLflow) and :mod:`observer` (Luenberger-observer residuals).
"""

__version__ = "0.1.0"

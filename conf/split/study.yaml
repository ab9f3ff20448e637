# The study's split by track section (section 7.1): train on sections 1-4, validate on
# section 6, test on section 5. Optional per subset: seeds: [...], speed_kmh_range: [lo, hi].
train: {sections: [1, 2, 3, 4]}
val: {sections: [6]}
test: {sections: [5]}

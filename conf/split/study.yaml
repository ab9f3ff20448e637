# The study's split by track section (section 7.1): train on sections 1-4, validate on
# section 6, test on section 5. Filters per subset, each optional (left out: all):
# sections: [...], seeds: [...], speed_kmh_range: [lo, hi], campaigns: [...]. No sample may be
# in two subsets, and subsets share a section only with disjoint seeds (a seed is one rail
# geometry in every campaign of the same track and spectrum).
train: {sections: [1, 2, 3, 4]}
val: {sections: [6]}
test: {sections: [5]}

# The diagnosis protocol: validation on held-out irregularity seeds over
# every section (the study's section 6 is straight track while its test section 5 is a curve,
# so a section split validates on other track than it tests), test on the seeds of the held-out
# campaign (simulate=diagnosis_test: seeds 100-103 at fixed speeds), which no choice sees:
# early stopping and model selection use val only. Build the dataset from both campaigns:
#   damperml-features features.campaign=[diagnosis,diagnosis-test] features.version=<version>
# (or test: {campaigns: [diagnosis-test]} to select the test runs by campaign).
# Seeds 0-53 and 60-99 train, 54-59 validate (dataset v1: seeds 0-11, train 0-8, val 9-11).
train: {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20,
                21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39,
                40, 41, 42, 43, 44, 45, 46, 47, 48, 49, 50, 51, 52, 53, 60, 61, 62, 63, 64,
                65, 66, 67, 68, 69, 70, 71, 72, 73, 74, 75, 76, 77, 78, 79, 80, 81, 82, 83,
                84, 85, 86, 87, 88, 89, 90, 91, 92, 93, 94, 95, 96, 97, 98, 99]}
val: {seeds: [54, 55, 56, 57, 58, 59]}
test: {seeds: [100, 101, 102, 103]}

# The validation protocol of `make validate-diagnosis` (scripts/validate_diagnosis.py --protocol).
# Every effect is validated on the first drive below on which it is validatable, or on the drive that
# `prefer` (at the end) names for it if it is validatable there. Validatable: twice its published detection
# floor on that drive (the 50 % point of its detection curve, rspose.diagnosis.floors) is at most the top of
# its realistic range. Its magnitudes are drawn in [2 x floor, max]; every drive that validates some effect
# also gets the control trials. Effects validatable on no drive are listed in the output's protocol.csv
# with their floors. The floors files say which trials they were measured on.
drives:
  - preset: diag        # 24 frames, ~6 s, one turn, 6 held-out queries
    floors: configs/detection_floors/diag.csv
  - preset: diag_long   # 48 frames, ~14 s, two turns, 12 held-out queries
    floors: configs/detection_floors/diag_long.csv
# prefer: an effect validatable on several drives is validated on the drive named here. GPS/INS noise, a
# Gauss-Markov error with a 2 s correlation, goes to diag_long: on diag its six fit frames span ~5.5 s, the
# error's own realisation there scatters by 0.51-1.08 sigma, and 23 of its 39 protocol fits (rounds 1-11, 14,
# 15) were within 25 %. On diag_long, 6 fresh protocol trials were 5/6 within 25 % and 5/6 covered
# (reports/diagnosis_validation/ins_noise_long_drive/).
prefer:
  ins_noise: diag_long

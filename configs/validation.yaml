# The validation protocol of `make validate-diagnosis` (scripts/validate_diagnosis.py --protocol).
# Every effect is validated on the first drive below on which it is validatable: twice its published
# detection floor on that drive (the 50 % point of its detection curve, rspose.diagnosis.floors) is at
# most the top of its realistic range. Its magnitudes are drawn in [2 x floor, max]; every drive that
# validates some effect also gets the control trials. Effects validatable on no drive are listed in
# the output's protocol.csv with their floors. The floors files say which trials they were measured on.
drives:
  - preset: diag        # 24 frames, ~6 s, one turn, 6 held-out queries
    floors: configs/detection_floors/diag.csv
  - preset: diag_long   # 48 frames, ~14 s, two turns, 12 held-out queries
    floors: configs/detection_floors/diag_long.csv

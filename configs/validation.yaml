# The validation protocol of `make validate-diagnosis` (scripts/validate_diagnosis.py --protocol), typed by
# rspose.validation.protocol.ValidationProtocol. Each effect is validated on the first drive below on which
# it is validatable (twice its published detection floor at most the top of its realistic range), or on the
# drive `prefer` names for it if it is validatable there, its magnitudes in [2 x floor, max]; the controls
# run on every drive used. Why ins_noise prefers diag_long: docs/diagnosis_constants.md.
drives:
  - preset: diag        # 24 frames, ~6 s, one turn, 6 held-out queries
    floors: configs/detection_floors/diag.csv
  - preset: diag_long   # 48 frames, ~14 s, two turns, 12 held-out queries
    floors: configs/detection_floors/diag_long.csv
prefer:
  ins_noise: diag_long

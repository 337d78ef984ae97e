# Overrides of the sim-to-real diagnosis (make diagnose; --diagnosis-config).
# Every key and its default live in src/rspose/diagnosis/config.py (DiagnosisConfig): a key set here
# overrides it, an unknown key or a wrong type is an error. What each measured constant measures and
# the command that regenerates it: docs/diagnosis_constants.md. One key can also be overridden on the
# command line: make diagnose SET=diagnosis.z_threshold=4
{}

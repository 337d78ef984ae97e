# rspose Streetview pipeline (paper Section IV-B): overrides only.
# Every default lives in the dataclasses of src/rspose/stages/config.py (and the option classes
# they compose); `python -m rspose.stages.config show` prints them all. Put here only the values
# you change, with their YAML key paths, e.g.
#
#   match:
#     ratio: 0.75
#
# Unknown keys and wrong types are errors. Changing a value reruns that stage and the stages
# downstream of it only. See docs/configuration.md.

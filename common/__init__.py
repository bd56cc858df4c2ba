"""What every layer of camarray shares and nothing of physics: the error hierarchy that the command line turns
into one line (:mod:`common.errors`), strict reading of TOML/JSON tables (:mod:`common.tables`) and atomic
JSON files (:mod:`common.jsonio`). It imports nothing of ours; every layer may import it."""

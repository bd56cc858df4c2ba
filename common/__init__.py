"""What every layer of camarray shares and nothing of physics: the error hierarchy that the command line turns
into one line (:mod:`common.errors`), strict reading of TOML/JSON tables (:mod:`common.tables`), atomic
JSON files (:mod:`common.jsonio`), output locks and write errors (:mod:`common.outputs`), progress bars
(:mod:`common.progress`), PFM files (:mod:`common.pfm`) and the choice of Dr.Jit back end (:mod:`common.jit`).
It imports nothing of ours; every layer may import it."""

"""The files the learner reads and writes: demonstration CSVs, environment and tube JSON, LASA.

Every reader checks its input with :mod:`learner.io.safe_json` (JSON) or its own parser and names
the file, line, column or JSON path of the first defect; every writer is atomic
(:mod:`learner.io.atomic`).
"""

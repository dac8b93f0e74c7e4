#!/bin/sh
# What is committed of the baselines-fast study when it pauses (run from the repository root, beside or after
# run.sh): the records (one file per run), the report with every run's best design scored again with
# 4 other MPPI seeds (episodes cached in report/rescore.jsonl, kept across reports), runs.json and the
# per-run table of the README (summarize.py, printed), combined/ (combine.py: the first and second
# databases as one grid) and the README's second-db and combined sections (readme_section.py).
#   WHEN="on YYYY-MM-DD" sh benchmarks/results/baselines-fast/publish.sh
set -e
D=benchmarks/results/baselines-fast
mkdir -p "$D/logs"
glso runs archive --db "$D/study.sqlite" -o "$D/records" > "$D/logs/archive.log"
tail -n 1 "$D/logs/archive.log"
cache=$(mktemp)
if [ -f "$D/report/rescore.jsonl" ]; then cp "$D/report/rescore.jsonl" "$cache"; fi
rm -rf "$D/report"
mkdir -p "$D/report"
if [ -s "$cache" ]; then cp "$cache" "$D/report/rescore.jsonl"; fi
rm -f "$cache"
nice -n 5 glso report --db "$D/study.sqlite" -o "$D/report" --rescore 4 --threads 1
# runs.json without this machine's paths
glso runs list --db "$D/study.sqlite" --json | python -c '
import json, sys
from pathlib import Path
root = str(Path.cwd())
runs = json.load(sys.stdin)
for run in runs:
    path = run.get("model_path")
    if path and path.startswith(root + "/"):
        run["model_path"] = path[len(root) + 1 :]
print(json.dumps(runs, indent=1))' > "$D/runs.json"
python "$D/summarize.py"
# both databases as one grid (combined/): every (task, series, seed) from the database that finished it
python "$D/combine.py"
# the README's sections from the reports, summarize.py and --status
python "$D/readme_section.py" --when "${WHEN:-when this section was written}"

#!/usr/bin/env bash
# Draw again every figure that README.md, docs/ and missions/*/README.md show: run the
# scenario (or the trials) behind each, with the project's virtual environment, and copy
# its PNGs into docs/.
#
#   scripts/figures.sh                 every figure set below, one run after another
#   scripts/figures.sh box_seize ...   only the sets named
#   scripts/figures.sh --list          the sets and the files each writes
#
# Runs go one at a time into runs/figures/<set> (FIGURES_RUNS overrides it). Every run is
# lockstep at the scenario's own seed, so the figures are the same on any machine. A run
# that fails its verdict copies nothing, and the script ends with status 1 naming it.
# ALLIANCE_PYTHON=/path/to/python uses that interpreter instead of .venv's (its packages,
# this checkout's code). docs/view_live.png is a browser screenshot and is not drawn here.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
runs="${FIGURES_RUNS:-$root/runs/figures}"
docs="$root/docs"
cd "$root" # python -m puts this checkout first on the path

# set: the command after "alliance", then "source=target" pairs (source in the run
# directory, target in docs/)
declare -A command files
command[box_seize]="chaos box_seize"
files[box_seize]="activity.png=box_seize_activity.png motivation-r2-left.png=box_seize_motivation.png arena.png=box_seize_arena.png"
command[box_genghis]="chaos box_genghis"
files[box_genghis]="activity.png=box_genghis_activity.png motivation-r2-left.png=box_genghis_motivation.png arena.png=box_genghis_arena.png"
command[waste_nofault]="chaos waste_nofault"
files[waste_nofault]="activity.png=waste_nofault_activity.png motivation-gold.png=waste_nofault_motivation_gold.png arena.png=waste_arena.png"
command[waste_trials]="trials hazardous_waste --trials 8"
files[waste_trials]="learning.png=waste_learning.png"
command[patrol_stuck_lossy]="chaos patrol_stuck_lossy"
files[patrol_stuck_lossy]="activity.png=patrol_stuck_activity.png motivation-r2.png=patrol_stuck_motivation_r2.png arena.png=patrol_stuck_arena.png progress.png=patrol_stuck_progress.png"
command[baton_empty_bay]="chaos baton_empty_bay"
files[baton_empty_bay]="activity.png=baton_empty_activity.png motivation-r4.png=baton_empty_motivation_r4.png objects.png=baton_empty_objects.png arena.png=baton_empty_arena.png"
order=(box_seize box_genghis waste_nofault waste_trials patrol_stuck_lossy baton_empty_bay)

if [ "${1:-}" = "--list" ]; then
    for set in "${order[@]}"; do
        echo "$set: alliance ${command[$set]} -> ${files[$set]}"
    done
    exit 0
fi
chosen=("$@")
[ "${#chosen[@]}" -gt 0 ] || chosen=("${order[@]}")
for set in "${chosen[@]}"; do
    if [ -z "${command[$set]:-}" ]; then
        echo "error: no figure set '$set' (expected one of: ${order[*]})" >&2
        exit 2
    fi
done

if [ -n "${ALLIANCE_PYTHON:-}" ]; then
    py="$ALLIANCE_PYTHON"
else
    bash "$root/scripts/bootstrap.sh"
    py="$root/.venv/bin/python"
fi

failed=()
for set in "${chosen[@]}"; do
    dir="$runs/$set"
    rm -rf "$dir"
    mkdir -p "$runs"
    echo "== $set: alliance ${command[$set]} --out $dir"
    # shellcheck disable=SC2086 # the command is words on purpose
    if ! "$py" -m alliance_app ${command[$set]} --out "$dir"; then
        echo "error: $set: the run failed (see $dir); its figures are not copied" >&2
        failed+=("$set")
        continue
    fi
    for pair in ${files[$set]}; do
        src="$dir/${pair%%=*}"
        dst="$docs/${pair#*=}"
        if [ ! -f "$src" ]; then
            echo "error: $set: the run drew no ${pair%%=*} (in $dir)" >&2
            failed+=("$set")
            continue
        fi
        cp "$src" "$dst"
        echo "   ${dst#"$root"/}"
    done
done
if [ "${#failed[@]}" -gt 0 ]; then
    echo "figures not drawn: ${failed[*]}" >&2
    exit 1
fi

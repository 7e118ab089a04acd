# shellcheck shell=bash
# Picking structures for the shell tests. Sourced:
#
#   source "$(dirname "$0")/../util/grids.sh"
#   BUILD_GRID=$(rt_buildable_grid "$DIR/in.jsonl")
#
# rt_buildable_grid FILE
#   The grid of the first demonstration in the JSONL file whose structure has at least 4 blocks
#   and no more than the material area holds at the start (12 cubes, 12 cylinders), so that a
#   build needs no refill; prints nothing when there is none.
rt_buildable_grid() {
  awk '{
    if (!match($0, /"grid": *"[^"]*"/)) next
    g = substr($0, RSTART, RLENGTH); sub(/^"grid": *"/, "", g); sub(/"$/, "", g)
    x = gsub(/x/, "x", g); o = gsub(/o/, "o", g)
    if (x <= 12 && o <= 12 && x + o >= 4) { print g; exit } }' "$1"
}

#!/usr/bin/env bash
# The comparison of the paper's Section 4 and beyond, as sweeps plus `compare`.
# Writes outputs/comparison/<setting>/ (jobs) and outputs/comparison/<setting>/report/.
# About 10 minutes on two cores (the first Case 3 job of a scenario trains its offline stage).
set -euo pipefail
out=${1:-outputs/comparison}
common="log.tensorboard=false"
sweep() {  # name, overrides...
  local name=$1; shift
  run-online -m "$@" $common hydra.sweep.dir="$out/$name" > "$out/$name.log" 2>&1
  compare "$out/$name" --out "$out/$name/report" > /dev/null
  echo "== $name"; cat "$out/$name/report/comparison.md"
}
mkdir -p "$out"
for T in 1 3; do
  # all cases at the paper's period, Cases 1-2 also where they are stable
  sweep "paper_${T}s_Ts1e-4" case=case1,case2,case3,pi,oracle duration=$T
  sweep "paper_${T}s_fast" case=case1,case2 case.Ts=1e-5 duration=$T
  # the default Case 3 (feedback-error learning) with its learning on and frozen
  sweep "paper_${T}s_case3_learning" case=case3 duration=$T case.adapt=true,false
  # the paper's online stage: Theorems 2-3 off and on, with its P-type term and with a PI-type C_X (no switch)
  sweep "paper_${T}s_case3_variants" case=case3_paper duration=$T \
    case.adapt_model=false,true case.adapt_controller=false,true
  sweep "paper_${T}s_case3_pi" case=case3_paper case.predictive=pi case.switch_s=false duration=$T \
    case.adapt_model=false,true case.adapt_controller=false,true
done
sweep "physical_1s" scenario=physical case=case3,pi,oracle duration=1
sweep "physical_1s_fast" scenario=physical case=case1,case2 case.Ts=1e-5 duration=1
sweep "mismatch_3s" scenario=mismatch case=case3,pi,oracle duration=3
sweep "mismatch_3s_case3_learning" scenario=mismatch case=case3 duration=3 case.adapt=true,false
sweep "mismatch_3s_case3" scenario=mismatch case=case3_paper duration=3 case.adapt_model=false,true \
  case.adapt_controller=false,true
sweep "mismatch_3s_case3_pi" scenario=mismatch case=case3_paper case.predictive=pi case.switch_s=false duration=3 \
  case.adapt_model=false,true case.adapt_controller=false,true

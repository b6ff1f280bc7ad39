#!/usr/bin/env bash
# The exact commands behind docs/results.md and the shipped default model (docs/model_card.md).
# On the 2-core CPU of this project: synthesis ~8 min (steps 1-2; ~55 min more in later steps), the
# shipped default ~18 h (23 parts: 76,800 windows from scratch, then continued, 1,364,800 in all),
# each baseline ~2 h, evaluation ~5 min a table, the ablations ~2 h (at the earlier 12,800-window budget).
set -euo pipefail
D=${1:-runs/results}
L=.venv/bin/livehps
mkdir -p "$D/runs"
# part "$1" against the part before it, "$2", on the validation splits, unmirrored, as every part is chosen
choose_on_val() {
  $L eval --no-mirror --no-refine --checkpoint "part $1=$D/runs/livehps_pp_part$1/checkpoint.pt,part $2=$D/runs/livehps_pp_part$2/checkpoint.pt" \
    --data "$VALS" --out "$D/table_part$1_val"
}
# the shipped weights from a training checkpoint: no optimiser state, no guidance network
ship() {
  .venv/bin/python -c "import sys; from pathlib import Path; from livehps.body import BodyModel; \
from livehps.models.checkpoint import model_from_checkpoint, save_model; \
save_model(Path(sys.argv[2]), model_from_checkpoint(sys.argv[1]), 'livehps++', BodyModel())" \
    "$1" src/livehps/models/weights/livehps_pp_small.pt
}
# ship part "$1" (from its run folder), then the test splits with capture's defaults beside part "$2", the
# network alone (--no-mirror) and --refine, the heading diagnosis and the capture bench (steps 17-19)
ship_and_test() {
  local weights=src/livehps/models/weights/livehps_pp_small.pt
  ship "$D/runs/livehps_pp_part$1/checkpoint.pt"
  $L eval --no-refine --checkpoint "part $1=$weights,part $2=$D/runs/livehps_pp_part$2/checkpoint.pt" \
    --data "$ETEST" --trivial "$ETRAIN" --render 0,9,10 --out "$D/table_part$1"
  $L eval --no-refine --no-mirror --checkpoint "part $1 --no-mirror=$weights" --data "$ETEST" --out "$D/table_part${1}_nomirror"
  $L eval --refine --checkpoint "part $1 --refine=$weights" \
    --data "$D/everyday/noisemotion/test.h5,$D/everyday/clean/test.h5" --out "$D/table_part${1}_refine"
  $L diagnose --data "$D/everyday/noisemotion/test.h5,$D/everyday/clean/test.h5"
  .venv/bin/python bench/capture.py
}
# 1. data: NoiseMotion-style and clean splits with the CMU clips (../shared/mocap/cmu: 89 takes,
#    subject 01 absent; --clips adds them to the library, split by clip apart from the library's own
#    clips, so the library's split stays as it was); crawl, roll, flips and get-ups form the ood split
#    (never trained on, reported apart); the random-joint clips train only. ~4 min here.
CMU=${CMU:-../shared/mocap/cmu}
$L synth --config noisemotion --out "$D/noisemotion" --workers 2 --sequences train=480,val=16,test=24,ood=16 --clips "$CMU"
$L synth --config clean --out "$D/clean" --workers 2 --sequences train=160,val=8,test=16,ood=8 --clips "$CMU"
TRAIN="$D/noisemotion/train.h5,$D/clean/train.h5"
VAL="$D/noisemotion/val.h5"
# 2. the default model: the paper's five stages from scratch on the library-only data (76,800
#    windows, ~2 h here; the shipped weights' first part: this run, made before commit 5f1661e, whose
#    config also held two random-joint clips out of training), then the continued schedule on the
#    data with CMU (`default`, 73,600 windows, ~1 h 10 min here). The baselines: the same recipe
#    from scratch at 76,800 windows (`livehps-baseline` matches `default-scratch`).
$L synth --config noisemotion --out "$D/library/noisemotion" --workers 2 --sequences train=240,val=16,test=16,ood=16
$L synth --config clean --out "$D/library/clean" --workers 2 --sequences train=80,val=8,test=16,ood=16
$L train --config default-scratch --out "$D/runs/livehps_pp_scratch" \
  --data "$D/library/noisemotion/train.h5,$D/library/clean/train.h5" --val "$D/library/noisemotion/val.h5"
$L train --config default --init "$D/runs/livehps_pp_scratch/checkpoint.pt" --out "$D/runs/livehps_pp" --data "$TRAIN" --val "$VAL"
$L train --config livehps-baseline --out "$D/runs/livehps" --data "$TRAIN" --val "$VAL"
$L train --config lidarcap-baseline --out "$D/runs/lidarcap" --data "$TRAIN" --val "$VAL"
$L train --config lip-baseline --out "$D/runs/lip" --data "$TRAIN" --val "$VAL"  # IMUs simulated from GT
# 3. Table 1, standard and paper-compatible metrics
CK="LiveHPS++=$D/runs/livehps_pp/checkpoint.pt,LiveHPS=$D/runs/livehps/checkpoint.pt,LiDARCap=$D/runs/lidarcap/checkpoint.pt,LIP=$D/runs/lip/checkpoint.pt"
TEST="$D/noisemotion/test.h5,$D/clean/test.h5,$D/noisemotion/ood.h5,$D/clean/ood.h5"
# (--no-segment: the paper's setting, every point to the network; these tables predate the segmenter)
$L eval --no-mirror --no-refine --checkpoint "$CK" --data "$TEST" --trivial "$TRAIN" --render 0,5,10 --out "$D/table1" --no-segment
$L eval --no-mirror --no-refine --checkpoint "$CK" --data "$TEST" --trivial "$TRAIN" --paper-compatible --out "$D/table1_paper" --no-segment
$L curves "LiveHPS++=$D/runs/livehps_pp,LiveHPS=$D/runs/livehps,LiDARCap=$D/runs/lidarcap,LIP=$D/runs/lip" \
  --out docs/results/learning_curves.png
# 4. the shipped weights: the default run without optimiser state or guidance network
ship "$D/runs/livehps_pp/checkpoint.pt"
# 5. Table 2 ablations and the KPO window study at the default budget (docs/results.md "Ablations";
#    ~8-11 min per variant here; the KPO window 32 row is the full model's run)
$L ablate --out "$D/ablation" --data "$TRAIN" --test "$TEST" --config default \
  --variants "full,Average translation,LIP translation,LiveHPS translation,w/o TBT,w/o NVP+KPO,short-term optimizer,long-term optimizer,frame-wise norm.,sequence-wise norm." \
  --window-sizes 1,8,32
# 6. recordings, robustness and motion import (docs/capture.md, docs/results.md, docs/motion.md)
.venv/bin/python scripts/recording_figure.py --out docs/results/recordings.png
.venv/bin/python bench/recording.py --frames 2000
.venv/bin/python bench/crop_memory.py --frames 240,480
.venv/bin/python bench/stream_soak.py --minutes 10
.venv/bin/python scripts/import_cmu.py --cmu ../shared/mocap/cmu --out "$D/cmu"  # subject 01 is never read
# import version 5 against 4 (docs/motion.md "Import version 5"; ~1.5 min each) and the KPO's fused scoring
.venv/bin/python scripts/import_cmu.py --cmu ../shared/mocap/cmu --out "$D/cmu_v4" --import-version 4
# import versions 6 (twists resolved by the limits) and 5 against 7 (clamped; docs/motion.md "Import versions 6 and 7")
.venv/bin/python scripts/import_cmu.py --cmu ../shared/mocap/cmu --out "$D/cmu_v6" --import-version 6
.venv/bin/python scripts/import_cmu.py --cmu ../shared/mocap/cmu --out "$D/cmu_v5" --import-version 5
.venv/bin/python bench/kpo.py
# 7. issue 15/16 figures of the latest session (docs/model.md "Training speed", docs/motion.md):
.venv/bin/python bench/train.py --models small,paper --baseline-ref 9e4dce9
.venv/bin/python bench/train.py --models small,paper --paths 9  # distinct points and short attention on/off (2026-12-25)
.venv/bin/python bench/train.py --models small,paper --baseline-ref 7485cdd
.venv/bin/python bench/error_budget.py "$D/val64/val.h5"  # where the error is made (docs/model.md)
$L train --config default-scratch --out "$D/runs/livehps_pp_scratch_cmu" --data "$TRAIN" --val "$VAL"  # ~1 h here
$L motion build --everyday 720 --out "$D/library6h"  # generator version 5: 248,931 frames at 10 Hz, ~9 min
$L motion coverage --leave-one-out 'deepmimic_*' --everyday 720  # docs/motion.md "Generator version 5"
$L motion coverage --leave-one-out 'deepmimic_*' --everyday 720 --library ../shared/mocap/cmu
$L motion coverage --leave-one-out 'deepmimic_*' --everyday 720 --everyday-version 4  # the version before
$L motion coverage $(for t in 06_04 07_02 06_15 60_04 02_09 60_11 60_01 02_06 61_04 61_01 61_11 131_01 05_05 06_08; do
  echo --clips "../shared/mocap/cmu/${t%%_*}/$t.bvh"; done) --everyday 720  # the CMU test takes, unseen
$L motion coverage --leave-one-out 'deepmimic_*' --everyday 720 --library ../shared/mocap/cmu --layered 3000  # ~6 min
$L motion coverage $(for t in 06_04 07_02 06_15 60_04 02_09 60_11 60_01 02_06 61_04 61_01 61_11 131_01 05_05 06_08; do
  echo --clips "../shared/mocap/cmu/${t%%_*}/$t.bvh"; done) --everyday 720 --layered 1000  # layered DeepMimic
.venv/bin/python scripts/everyday_sheet.py --out docs/results/everyday_sheet.png
.venv/bin/python scripts/everyday_sheet.py --layered --seeds 5,1,2,3,4,0 --out docs/results/layered_sheet.png
# arm variants (docs/motion.md "Arm variants"): coverage with 1,000 of them, and their contact sheet
$L motion coverage --leave-one-out 'deepmimic_*' --everyday 720 --library ../shared/mocap/cmu --arm-variants 1000  # ~5 min
.venv/bin/python scripts/everyday_sheet.py --arms --seeds 0,1,2,3,4,5 --out docs/results/arm_variants_sheet.png
# 8. the shipped default of this session (docs/model_card.md part 3, docs/results.md): the data with
#    120 generated everyday clips (generator version 4, cached after the first build) and the CMU
#    takes (import version 4), ~10 min; the default schedule continued from part 2 (the previous
#    shipped file, git show 20e771a:src/livehps/models/weights/livehps_pp_small.pt), ~40 min; eval ~5 min.
$L synth --config noisemotion --everyday 120 --out "$D/everyday/noisemotion" --workers 2 --sequences train=1000,val=16,test=24,ood=16 --clips "$CMU"
$L synth --config clean --everyday 120 --out "$D/everyday/clean" --workers 2 --sequences train=320,val=8,test=16,ood=8 --clips "$CMU"
ETRAIN="$D/everyday/noisemotion/train.h5,$D/everyday/clean/train.h5"
EVAL="$D/everyday/noisemotion/val.h5"
ETEST="$D/everyday/noisemotion/test.h5,$D/everyday/clean/test.h5,$D/everyday/noisemotion/ood.h5"
git show 20e771a:src/livehps/models/weights/livehps_pp_small.pt > "$D/part2.pt"
$L train --config default --init "$D/part2.pt" --out "$D/runs/livehps_pp_everyday" \
  --data "$ETRAIN" --val "$EVAL"
ship "$D/runs/livehps_pp_everyday/checkpoint.pt"  # the shipped file then
$L eval --no-mirror --no-refine --checkpoint "LiveHPS++ part 3=$D/runs/livehps_pp_everyday/checkpoint.pt,LiveHPS++ part 2=$D/part2.pt" \
  --data "$ETEST" --trivial "$ETRAIN" --render 0,5,9,10 --out "$D/table_everyday" \
  --no-segment
$L motion coverage --leave-one-out 'deepmimic_*' --everyday 720 --library "$CMU"  # with the CMU takes

# 9. the human segmenter and the shipped default's part 4 (docs/model.md "Human segmenter",
#    docs/model_card.md): the segmenter on the simulator's point labels of the step-8 data (~18 min),
#    then part 3 continued on the points it keeps (`default-segmented`, 30 min: part 4) and the same
#    schedule once more from part 4 (35 min: part 5, the shipped file); eval ~2 min.
$L train-segmenter --out "$D/runs/segmenter" --data "$ETRAIN" --val "$EVAL"
cp "$D/runs/segmenter/segmenter.pt" src/livehps/models/weights/segmenter_small.pt
cp "$D/runs/segmenter/segmenter.pt.sha256" src/livehps/models/weights/segmenter_small.pt.sha256
$L train --config default-segmented --init "$D/runs/livehps_pp_everyday/checkpoint.pt" --out "$D/runs/livehps_pp_segmented" \
  --data "$ETRAIN" --val "$EVAL"
$L train --config default-segmented --init "$D/runs/livehps_pp_segmented/checkpoint.pt" --out "$D/runs/livehps_pp_part5" \
  --data "$ETRAIN" --val "$EVAL"
ship "$D/runs/livehps_pp_part5/checkpoint.pt"  # the shipped file now
$L eval --no-mirror --no-refine --checkpoint "part 5 (shipped)=src/livehps/models/weights/livehps_pp_small.pt,part 4=$D/runs/livehps_pp_segmented/checkpoint.pt" \
  --data "$ETEST" --trivial "$ETRAIN" --render 0,9,10 --out "$D/table_segmented"

# 10. the shipped default's parts 6 and 7 (docs/model.md "A wider tracker", "Joint loss";
#     docs/model_card.md): part 5 widened to `small-wide` (Net2WiderNet at --init) and trained on
#     the segmented inputs (`default-wide`, 50 min here: part 6), then with the joint terms scored by
#     distance (`default-wide-euclidean`, 40 min: part 7) and once more, shorter (30 min: part 8,
#     the shipped file); eval ~5 min.
git show 8944393:src/livehps/models/weights/livehps_pp_small.pt > "$D/part5.pt"
$L train --config default-wide --init "$D/part5.pt" --out "$D/runs/livehps_pp_part6" --data "$ETRAIN" --val "$EVAL"
$L train --config default-wide-euclidean --init "$D/runs/livehps_pp_part6/checkpoint.pt" \
  --out "$D/runs/livehps_pp_part7" --data "$ETRAIN" --val "$EVAL"
$L train --config default-wide-euclidean-more --init "$D/runs/livehps_pp_part7/checkpoint.pt" \
  --out "$D/runs/livehps_pp_part8" --data "$ETRAIN" --val "$EVAL"  # 30 min: part 8
ship "$D/runs/livehps_pp_part8/checkpoint.pt"  # the shipped file now
$L eval --no-mirror --no-refine --checkpoint "part 8 (shipped)=src/livehps/models/weights/livehps_pp_small.pt,part 7=$D/runs/livehps_pp_part7/checkpoint.pt,part 5=$D/part5.pt" \
  --data "$ETEST" --trivial "$ETRAIN" --render 0,9,10 --out "$D/table_part8"

# (steps 1-10 evaluate with --no-refine: their tables were measured before the refinement was the default)
# 11. the shipped default's part 9 (docs/model.md "Test-time refinement", docs/model_card.md): part 8
#     trained on with the acceleration term (`default-wide-smooth`, ~60 min on a quiet machine here),
#     the shipped file; eval with the refinement (--refine) and without it (the default; ~8 min).
$L train --config default-wide-smooth --init "$D/runs/livehps_pp_part8/checkpoint.pt" \
  --out "$D/runs/livehps_pp_part9" --data "$ETRAIN" --val "$EVAL"
ship "$D/runs/livehps_pp_part9/checkpoint.pt"  # the shipped file now
$L eval --no-mirror --refine --checkpoint "part 9 (shipped)=src/livehps/models/weights/livehps_pp_small.pt,part 8=$D/runs/livehps_pp_part8/checkpoint.pt" \
  --data "$ETEST" --trivial "$ETRAIN" --render 0,9,10 --out "$D/table_part9"
$L eval --no-mirror --no-refine --checkpoint "part 9 (shipped)=src/livehps/models/weights/livehps_pp_small.pt,part 8=$D/runs/livehps_pp_part8/checkpoint.pt" \
  --data "$ETEST" --out "$D/table_part9_no_refine"

# 12. the second and third segmenters (docs/model.md "The second and third segmenters"): the first
#     trained three times as long (`segmenter-long`, ~47 min here), then with per-point motion
#     features (`segmenter-motion`, ~48 min), each chosen on noisemotion/val and on val64 (64
#     sequences of the validation clips, the first 16 noisemotion/val's; 2 min) against the one
#     before; the third is shipped; part 9 (trained behind the first) behind each on the test
#     splits (~5 min each).
$L synth --config noisemotion --everyday 120 --clips "$CMU" --sequences val=64 --out "$D/val64"
$L train-segmenter --config segmenter-long --out "$D/runs/segmenter2" --data "$ETRAIN" --val "$EVAL"
$L train-segmenter --config segmenter-motion --out "$D/runs/segmenter3" --data "$ETRAIN" --val "$EVAL"
for S in 2 3; do
  $L eval --no-mirror --no-refine --segmenter "$D/runs/segmenter$S/segmenter.pt" --checkpoint "part 9 + segmenter $S=src/livehps/models/weights/livehps_pp_small.pt" \
    --data "$D/val64/val.h5,$EVAL,$D/everyday/clean/val.h5" --out "$D/table_segmenter${S}_val"
  $L eval --no-mirror --no-refine --segmenter "$D/runs/segmenter$S/segmenter.pt" --checkpoint "part 9 + segmenter $S=src/livehps/models/weights/livehps_pp_small.pt" \
    --data "$ETEST" --trivial "$ETRAIN" --render 0,9,10 --out "$D/table_part9_segmenter$S"
done
cp "$D/runs/segmenter3/segmenter.pt" src/livehps/models/weights/segmenter_small.pt
cp "$D/runs/segmenter3/segmenter.pt.sha256" src/livehps/models/weights/segmenter_small.pt.sha256

# 13. the shipped default's part 10 (docs/results.md, docs/model_card.md): part 9 trained on with its
#     own recipe behind the third segmenter (`default-wide-smooth`; `segmenter: shipped` is the third
#     now; 39 min on a quiet machine here), chosen over part 9 on val64 and the validation splits
#     (~1 min), then the test splits (~3 min).
cp src/livehps/models/weights/livehps_pp_small.pt "$D/part9.pt"
$L train --config default-wide-smooth --init "$D/part9.pt" --out "$D/runs/livehps_pp_part10" --data "$ETRAIN" --val "$EVAL"
$L eval --no-mirror --no-refine --checkpoint "part 10=$D/runs/livehps_pp_part10/checkpoint.pt,part 9=$D/part9.pt" \
  --data "$D/val64/val.h5,$EVAL,$D/everyday/clean/val.h5" --out "$D/table_part10_val"
ship "$D/runs/livehps_pp_part10/checkpoint.pt"  # the shipped file now
$L eval --no-mirror --no-refine --checkpoint "part 10=src/livehps/models/weights/livehps_pp_small.pt,part 9=$D/part9.pt" \
  --data "$ETEST" --trivial "$ETRAIN" --render 0,9,10 --out "$D/table_part10"
$L eval --no-mirror --refine --checkpoint "part 10=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$D/everyday/noisemotion/test.h5,$D/everyday/clean/test.h5" --out "$D/table_part10_refine"

# 14. LiveHPS++ vs LiveHPS at an equal budget (docs/results.md "... 76,800 windows each"): both
#     from scratch on part 3's data, the paper's recipe for each (~33 and ~31 min here), evaluated
#     behind the shipped segmenter (~1 min).
$L train --config default-scratch --out "$D/runs/equal_livehps_pp" --data "$ETRAIN" --val "$EVAL"
$L train --config livehps-baseline --out "$D/runs/equal_livehps" --data "$ETRAIN" --val "$EVAL"
$L eval --no-mirror --no-refine --checkpoint "LiveHPS++ (76800 windows)=$D/runs/equal_livehps_pp/checkpoint.pt,LiveHPS (76800 windows)=$D/runs/equal_livehps/checkpoint.pt" \
  --data "$ETEST" --trivial "$ETRAIN" --out "$D/table_equal_budget"
$L curves "LiveHPS++ (76800 windows)=$D/runs/equal_livehps_pp,LiveHPS (76800 windows)=$D/runs/equal_livehps" \
  --out docs/results/learning_curves_equal_budget.png

# 15. part 11 (docs/results.md, docs/model.md "Copies do not part under Adam"): part 10 trained on
#     with its own recipe once more (~36 min here), against three runs of the same recipe on a
#     256-wide pooled feature (`small-wide-g256`) widened from part 10 by copies (stopped at step
#     600), by fresh units and by fresh units plus redrawn duplicates (stopped at step 1,500);
#     chosen on val64 and the validation splits (~1 min), then the test splits (~3 min).
cp src/livehps/models/weights/livehps_pp_small.pt "$D/part10.pt"
$L train --config default-wide-smooth --init "$D/part10.pt" --out "$D/runs/livehps_pp_part11" --data "$ETRAIN" --val "$EVAL"
$L train --config default-wide-g256-fresh --init "$D/part10.pt" --out "$D/runs/part11_g256_fresh" --data "$ETRAIN" --val "$EVAL"
$L train --config default-wide-g256 --init "$D/part10.pt" --out "$D/runs/part11_g256_copy" --data "$ETRAIN" --val "$EVAL" --stop-after 600
$L train --config default-wide-g256-refresh --init "$D/part10.pt" --out "$D/runs/part11_g256_refresh" --data "$ETRAIN" --val "$EVAL" --stop-after 1500
$L eval --no-mirror --no-refine --checkpoint "part 11=$D/runs/livehps_pp_part11/checkpoint.pt,part 11 g256 fresh=$D/runs/part11_g256_fresh/checkpoint.pt,part 10=$D/part10.pt" \
  --data "$D/val64/val.h5,$EVAL,$D/everyday/clean/val.h5" --out "$D/table_part11_val"
$L curves "part 11=$D/runs/livehps_pp_part11,g256 fresh=$D/runs/part11_g256_fresh,g256 copies=$D/runs/part11_g256_copy,g256 refresh=$D/runs/part11_g256_refresh" \
  --out docs/results/learning_curves_part11.png
ship "$D/runs/livehps_pp_part11/checkpoint.pt"  # the shipped file now
$L eval --no-mirror --no-refine --checkpoint "part 11=src/livehps/models/weights/livehps_pp_small.pt,part 10=$D/part10.pt" \
  --data "$ETEST" --trivial "$ETRAIN" --render 0,9,10 --out "$D/table_part11"

# 16. parts 12-14 (docs/results.md "part 14"): part 11 trained on with its own recipe three more
#     times (~31-37 min each here), each chosen over the one before on val64 and the validation
#     splits (~1 min each), then the test splits (~3 min), --refine and --mirror on them (~4 min).
cp src/livehps/models/weights/livehps_pp_small.pt "$D/part11.pt"
$L train --config default-wide-smooth --init "$D/part11.pt" --out "$D/runs/livehps_pp_part12" --data "$ETRAIN" --val "$EVAL"
$L train --config default-wide-smooth --init "$D/runs/livehps_pp_part12/checkpoint.pt" --out "$D/runs/livehps_pp_part13" \
  --data "$ETRAIN" --val "$EVAL"
$L train --config default-wide-smooth --init "$D/runs/livehps_pp_part13/checkpoint.pt" --out "$D/runs/livehps_pp_part14" \
  --data "$ETRAIN" --val "$EVAL"
VALS="$D/val64/val.h5,$EVAL,$D/everyday/clean/val.h5"
$L eval --no-mirror --no-refine --checkpoint "part 12=$D/runs/livehps_pp_part12/checkpoint.pt,part 11=$D/part11.pt" --data "$VALS" \
  --out "$D/table_part12_val"
choose_on_val 13 12
choose_on_val 14 13
$L curves "part 12=$D/runs/livehps_pp_part12,part 13=$D/runs/livehps_pp_part13,part 14=$D/runs/livehps_pp_part14" \
  --out docs/results/learning_curves_part14.png
ship "$D/runs/livehps_pp_part14/checkpoint.pt"  # the shipped file now
$L eval --no-mirror --no-refine --checkpoint "part 14=src/livehps/models/weights/livehps_pp_small.pt,part 11=$D/part11.pt" \
  --data "$ETEST" --trivial "$ETRAIN" --render 0,9,10 --out "$D/table_part14"
$L eval --no-mirror --refine --checkpoint "part 14=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$D/everyday/noisemotion/test.h5,$D/everyday/clean/test.h5" --out "$D/table_part14_refine"
$L eval --no-refine --mirror --checkpoint "part 14 --mirror=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$ETEST" --out "$D/table_part14_mirror"

# 17. parts 15-16 and the defaults of 2026-12-18 (docs/results.md "part 16"): part 14 trained on
#     with its own recipe twice more (~38-50 min each here), each chosen over the one before on the
#     validation splits (unmirrored, as before); then the test splits with capture's new defaults
#     (segmenter and mirror averaging), the network alone (--no-mirror) and --refine (~15 min).
$L train --config default-wide-smooth --init "$D/runs/livehps_pp_part14/checkpoint.pt" --out "$D/runs/livehps_pp_part15" \
  --data "$ETRAIN" --val "$EVAL"
$L train --config default-wide-smooth --init "$D/runs/livehps_pp_part15/checkpoint.pt" --out "$D/runs/livehps_pp_part16" \
  --data "$ETRAIN" --val "$EVAL"
choose_on_val 15 14
choose_on_val 16 15
$L curves "part 14=$D/runs/livehps_pp_part14,part 15=$D/runs/livehps_pp_part15,part 16=$D/runs/livehps_pp_part16" \
  --out docs/results/learning_curves_part16.png
ship_and_test 16 14

# 18. parts 17-18 (docs/model.md "Mirror augmentation and three times the scenes", docs/results.md
#     "part 18"): three times the training scenes (a sequence depends on its split and index only:
#     the first 1,000 / 320 are the ones above, their parts linked, not regenerated; ~18 min here) and
#     every training window also mirrored (default-wide-mirror), from part 16, twice (~32-40 min each
#     here), each chosen over the one before on the validation splits (unmirrored); then the test splits
#     with capture's defaults, the network alone and --refine.
for S in noisemotion clean; do
  [ -d "$D/scenes3/$S/parts/train" ] || { mkdir -p "$D/scenes3/$S/parts" && cp -al "$D/everyday/$S/parts/train" "$D/scenes3/$S/parts/"; }
done
$L synth --config noisemotion --everyday 120 --out "$D/scenes3/noisemotion" --workers 2 --sequences train=3000 --clips "$CMU"
$L synth --config clean --everyday 120 --out "$D/scenes3/clean" --workers 2 --sequences train=960 --clips "$CMU"
STRAIN="$D/scenes3/noisemotion/train.h5,$D/scenes3/clean/train.h5"
$L train --config default-wide-mirror --init "$D/runs/livehps_pp_part16/checkpoint.pt" --out "$D/runs/livehps_pp_part17" \
  --data "$STRAIN" --val "$EVAL"
$L train --config default-wide-mirror --init "$D/runs/livehps_pp_part17/checkpoint.pt" --out "$D/runs/livehps_pp_part18" \
  --data "$STRAIN" --val "$EVAL"
choose_on_val 17 16
choose_on_val 18 17
$L curves "part 16=$D/runs/livehps_pp_part16,part 17=$D/runs/livehps_pp_part17,part 18=$D/runs/livehps_pp_part18" \
  --out docs/results/learning_curves_part18.png
# the ablation: part 17's data without its mirror augmentation (docs/model.md "Which change pays how much")
$L train --config default-wide-smooth --init "$D/runs/livehps_pp_part16/checkpoint.pt" --out "$D/runs/livehps_pp_part17_nomirror" \
  --data "$STRAIN" --val "$EVAL"
$L eval --no-mirror --no-refine --checkpoint "part 17 without mirror augmentation=$D/runs/livehps_pp_part17_nomirror/checkpoint.pt" \
  --data "$VALS" --out "$D/table_part17_nomirror_val"
ship_and_test 18 16

# 19. parts 19-20 (docs/model.md "Six times the scenes", docs/results.md "part 20"): twice part 18's
#     training scenes again (sequences 3,000-5,999 / 960-1,919 new, the earlier ones linked; ~23 min
#     here), the same recipe, from part 18, twice (~37 min each here, ~6 min of it segmenting the
#     training windows at load), each chosen over the one before on the validation splits; then the
#     test splits as in step 18. The fourth segmenter, tried and not kept (docs/model.md "Human segmenter").
for S in noisemotion clean; do
  [ -d "$D/scenes6/$S/parts/train" ] || { mkdir -p "$D/scenes6/$S/parts" && cp -al "$D/scenes3/$S/parts/train" "$D/scenes6/$S/parts/"; }
done
$L synth --config noisemotion --everyday 120 --out "$D/scenes6/noisemotion" --workers 2 --sequences train=6000 --clips "$CMU"
$L synth --config clean --everyday 120 --out "$D/scenes6/clean" --workers 2 --sequences train=1920 --clips "$CMU"
S6TRAIN="$D/scenes6/noisemotion/train.h5,$D/scenes6/clean/train.h5"
$L train-segmenter --config segmenter-motion-scenes --out "$D/runs/segmenter4" --data "$S6TRAIN" --val "$D/val64/val.h5"
$L eval --no-mirror --no-refine --checkpoint "part 18 behind the fourth segmenter=$D/runs/livehps_pp_part18/checkpoint.pt" \
  --segmenter "$D/runs/segmenter4/segmenter.pt" --data "$D/val64/val.h5,$EVAL" --out "$D/table_part18_segmenter4_val"
$L train --config default-wide-mirror --init "$D/runs/livehps_pp_part18/checkpoint.pt" --out "$D/runs/livehps_pp_part19" \
  --data "$S6TRAIN" --val "$EVAL"
$L train --config default-wide-mirror --init "$D/runs/livehps_pp_part19/checkpoint.pt" --out "$D/runs/livehps_pp_part20" \
  --data "$S6TRAIN" --val "$EVAL"
choose_on_val 19 18
choose_on_val 20 19
$L curves "part 18=$D/runs/livehps_pp_part18,part 19=$D/runs/livehps_pp_part19,part 20=$D/runs/livehps_pp_part20" \
  --out docs/results/learning_curves_part20.png
ship_and_test 20 18

# 20. parts 21-23 (docs/model.md "Fine-tuning alone", docs/results.md "part 23"): the end-to-end
#     stage alone from the part before (38,400 windows each, 29-34 min of training here, plus the
#     segmenting at load), on step 19's scenes, part 23 at half the learning rate; each chosen over
#     the one before on the validation splits, then the test splits as in step 18.
$L train --config default-wide-mirror-finetune --init "$D/runs/livehps_pp_part20/checkpoint.pt" \
  --out "$D/runs/livehps_pp_part21" --data "$S6TRAIN" --val "$EVAL"
$L train --config default-wide-mirror-finetune --init "$D/runs/livehps_pp_part21/checkpoint.pt" \
  --out "$D/runs/livehps_pp_part22" --data "$S6TRAIN" --val "$EVAL"
choose_on_val 21 20
choose_on_val 22 21
$L curves "part 20=$D/runs/livehps_pp_part20,part 21=$D/runs/livehps_pp_part21,part 22=$D/runs/livehps_pp_part22" \
  --out docs/results/learning_curves_part22.png
ship_and_test 22 20
$L train --config default-wide-mirror-finetune-low --init "$D/runs/livehps_pp_part22/checkpoint.pt" \
  --out "$D/runs/livehps_pp_part23" --data "$S6TRAIN" --val "$EVAL"
choose_on_val 23 22
$L curves "part 21=$D/runs/livehps_pp_part21,part 22=$D/runs/livehps_pp_part22,part 23=$D/runs/livehps_pp_part23" \
  --out docs/results/learning_curves_part23.png
ship_and_test 23 22

# 21. the body gate (docs/model.md "The body gate"; off by default): the oracle segmenter and the
#     gate's settings on the validation splits (~1 min a variant), then the test splits once with
#     and without it (~2 min each), D = step 19's everyday splits as for part 23.
.venv/bin/python scripts/gate_study.py --data "$D/val64/val.h5,$EVAL" \
  --variants none,oracle,0.35:0.9:1,0.25:0.9:1,0.25:1.01:1,0.18:0.9:1,0.14:0.9:1,0.18:0.9:2,0.18:0.9:3,0.22:0.9:2,0.18:0.8:2
$L eval --no-refine --gate --checkpoint "part 23 + gate=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$ETEST" --out "$D/table_part23_gate"
$L eval --no-refine --no-gate --checkpoint "part 23=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$ETEST" --out "$D/table_part23_nogate"
# the fifth segmenter, tried and not kept (docs/model.md "Human segmenter"): the third trained on with
# non-human points weighted 3x, on the first 900 noisemotion training scenes (~5 min + 11 min here)
$L synth --config noisemotion --everyday 120 --clips "$CMU" --sequences train=900 --out "$D/train900" --workers 2
$L train-segmenter --config segmenter-motion-precise --out "$D/runs/segmenter5" --data "$D/train900/train.h5" \
  --val "$D/val64/val.h5"
$L eval --no-refine --no-mirror --segmenter "$D/runs/segmenter5/segmenter.pt" \
  --checkpoint "part 23 + segmenter 5=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$D/val64/val.h5,$EVAL,$D/everyday/clean/val.h5" --out "$D/table_part23_segmenter5_val"

# 22. the solver trained on body-model samples (docs/model.md "The solver trained on body-model
#     samples"; tried, not kept): 22 min of pre-training, then the solver stage alone from it and
#     from the shipped model (~7 min each here, on 900 + 300 new training scenes, ~8 min), each scored
#     on val64 by bench/error_budget.py (~1 min each).
.venv/bin/python scripts/solver_pretrain.py --out "$D/runs/solver_pretrain/solver.pt" --clips "$CMU" --everyday 120 --minutes 22
.venv/bin/python bench/error_budget.py "$D/val64/val.h5" --solver "$D/runs/solver_pretrain/solver.pt" --zero-feature
$L synth --config noisemotion --everyday 120 --out "$D/d7/noisemotion" --workers 2 --sequences train=900 --clips "$CMU"
$L synth --config clean --everyday 120 --out "$D/d7/clean" --workers 2 --sequences train=300 --clips "$CMU"
D7TRAIN="$D/d7/noisemotion/train.h5,$D/d7/clean/train.h5"
$L train --config solver-finetune --init "$D/runs/solver_pretrain/solver.pt" --out "$D/runs/solver_ft_pretrained" \
  --data "$D7TRAIN" --val "$EVAL"
$L train --config solver-finetune --init src/livehps/models/weights/livehps_pp_small.pt --out "$D/runs/solver_ft_shipped" \
  --data "$D7TRAIN" --val "$EVAL"
for R in solver_ft_pretrained solver_ft_shipped; do
  .venv/bin/python bench/error_budget.py "$D/val64/val.h5" --solver "$D/runs/$R/checkpoint.pt"
done
# the same with the shipped network's own KPO error as the noise (~2 min to measure it, 15 min of training)
.venv/bin/python scripts/solver_pretrain.py --out "$D/runs/solver_pretrain_kpo/solver.pt" --clips "$CMU" --everyday 120 \
  --minutes 15 --noise-from "$D/d7/noisemotion/train.h5" --noise-windows 2000
.venv/bin/python bench/error_budget.py "$D/val64/val.h5" --solver "$D/runs/solver_pretrain_kpo/solver.pt" --zero-feature

# 23. the refinement's prior chosen again for the shipped network (docs/model.md "Test-time
#     refinement"; ~100 s a variant on val64 + noisemotion/val), then the test splits with --refine (~1 min).
.venv/bin/python bench/refine.py --data "$D/val64/val.h5,$EVAL" "prior=0.1" "prior=0.1,iterations=64" "prior=0.3" \
  "prior=1.0" "prior=10" "prior=30" "prior=0.1,points=1.0" "prior=10,points=1.0" "iterations=48" "lr=0.02" \
  "lr=0.005,iterations=48" "smooth=3.0" "joints=0.3" "joints=0.1" "joints=0.3,smooth=0.3"
$L eval --refine --checkpoint "part 23 --refine=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$ETEST" --out "$D/table_part23_refine_prior3"

# 24. part 24 on issue 16's motion (docs/model.md "Part 24 on issue 16's motion"; tried, not kept):
#     2,000 new scenes (~19 min here) beside step 22's 1,200, the low-rate fine-tuning stage from the
#     shipped part 23 (~22 min), chosen on the validation splits (~1 min).
$L synth --config noisemotion-motion5 --everyday 360 --clips "$CMU" --sequences train=1500 \
  --out "$D/m5/noisemotion" --workers 2
$L synth --config clean-motion5 --everyday 360 --clips "$CMU" --sequences train=500 \
  --out "$D/m5/clean" --workers 2
$L train --config default-wide-mirror-finetune-low --init src/livehps/models/weights/livehps_pp_small.pt \
  --out "$D/runs/livehps_pp_part24" --data "$D7TRAIN,$D/m5/noisemotion/train.h5,$D/m5/clean/train.h5" --val "$EVAL"
$L eval --no-mirror --no-refine --checkpoint "part 24=$D/runs/livehps_pp_part24/checkpoint.pt,part 23=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$D/val64/val.h5,$EVAL,$D/everyday/clean/val.h5" --out "$D/table_part24_val"

# 25. the refinement made continuous in its input (docs/model.md "Continuous in its input"): rounding's
#     effect on four validation sequences (~1 min a variant), the accuracy of each variant (~1 min
#     each), then the test splits with --refine (~1 min) and the capture bench.
for SEG in "" "--no-segment"; do
  .venv/bin/python bench/refine.py --data "$EVAL" --continuity 0,3,6,9 $SEG "match_every=4,eps=1.0e-8,lr=0.01" \
    "eps=1.0e-8,lr=0.01" "match_every=4"
done
.venv/bin/python bench/refine.py --data "$D/val64/val.h5,$EVAL" "match_every=4,eps=1.0e-8,lr=0.01" \
  "eps=1.0e-8,lr=0.01" "eps=0.03,lr=0.01" "eps=0.1,lr=0.01" "eps=0.3,lr=0.01" "match_every=16,lr=0.01" \
  "prior=1.0" "prior=10" "points=1.0" "iterations=48" "match_every=16,eps=0.03,lr=0.01" "points=0.5" \
  "vertex_stride=4" "point_scale=0.03"
$L eval --refine --checkpoint "part 23 --refine=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$ETEST" --out "$D/table_part23_refine_continuous"
$L eval --refine --gate --checkpoint "part 23 --refine --gate=src/livehps/models/weights/livehps_pp_small.pt" \
  --data "$D/val64/val.h5,$EVAL" --out "$D/table_part23_refine_continuous_gate_val"
.venv/bin/python bench/capture.py

# 26. issue 15: fine-tuning at batch 32 on every 16th vertex (docs/model.md "Fine-tuning at batch 32 on
#     every 16th vertex"): the learning curve before and after (~8 min, side by side with one thread
#     each; the "before" file is git show 7575e26:src/livehps/configs/train/default-scratch-quarter.yaml),
#     then the speed against the commit before, in one process (~3 min).
git show 7575e26:src/livehps/configs/train/default-scratch-quarter.yaml > "$D/quarter_before.yaml"
$L train --config "$D/quarter_before.yaml" --out "$D/runs/lc16_before" --data "$D7TRAIN" --val "$EVAL" &
$L train --config default-scratch-quarter --out "$D/runs/lc16_after" --data "$D7TRAIN" --val "$EVAL"
wait
$L curves "before - stride 8 - fine-tuning 50 x 16=$D/runs/lc16_before,after - stride 16 - fine-tuning 25 x 32=$D/runs/lc16_after" \
  --out docs/results/finetune_batch32_learning_curve.png
.venv/bin/python bench/train.py --models small --baseline-ref 7575e26 --same-process 7
.venv/bin/python bench/train.py --models small --baseline-ref 7575e26 --same-process 11 --stages solver,finetune
.venv/bin/python bench/train.py --models small --baseline-ref 7575e26  # separate processes, best of 2 each

#!/usr/bin/env bash
# usage: probe.sh NAME [--set K=V ...]; fine-tunes 200k RL steps from the 200k warm start (experiment branch /tmp/ftwt)
set -u
cd /work/main
export PYTHONPATH=/tmp/ftwt OMP_NUM_THREADS=1
name=$1; shift
.venv/bin/visnav train --algo improved-reinforce --config configs/pretrained.yaml --seed 1 \
  --steps 200000 --out /tmp/ft2/$name --no-progress \
  --set imitation_steps=0 --set eval_every=0 --set checkpoint_every=50000 --set keep_checkpoints=6 \
  --set anneal_lr=false --set finetune_from=/tmp/ft/warm200k \
  --set n_steps=16 --set gae_lambda=0.97 --set epsilon_start=0 --set epsilon_end=0 --set ent_coef=0 \
  "$@" > /tmp/ft2/$name.log 2>&1
echo "train done rc=$?" >> /tmp/ft2/$name.log
for ck in /tmp/ft2/$name/checkpoints/step_*.safetensors; do
  step=$(basename $ck .safetensors)
  .venv/bin/visnav evaluate --checkpoint $ck --suite sim --split train --episodes 400 --json \
    > /tmp/ft2/$name.$step.json 2>/dev/null
done
echo all done >> /tmp/ft2/$name.log

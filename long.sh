#!/bin/bash
. /work/main/.venv/bin/activate
cd /work/runs
while [ ! -f scan.done ]; do sleep 10; done
for a in 22 26; do
  granel run quick$a.toml --np 2 --packing /work/runs/chute-quick.packing --out /work/runs/quick-$a > quick$a.log 2>&1
done
granel run inclined-chute --size paper --np 2 --out /work/runs/chute-paper > paper.log 2>&1
echo done > long.done

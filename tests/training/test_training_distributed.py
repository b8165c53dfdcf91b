"""torch.distributed (gloo on CPU): two ranks train in step, rank 0 writes the checkpoint."""
from __future__ import annotations

import pytest

import os
from pathlib import Path

import torch
import torch.multiprocessing as mp

from sim_replay.flights.loopback import free_port


def _worker(rank: int, world: int, port: int, out: str) -> None:
    os.environ.update({"WORLD_SIZE": str(world), "RANK": str(rank), "LOCAL_RANK": str(rank),
                       "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port)})
    torch.set_num_threads(1)
    from test_training_pipeline import _config, _toy_videos
    from tracker.training.data import PairSampler, WeightedSource
    from tracker.training.trainer import Trainer

    tr = Trainer(_config(samples_per_epoch=16, batch_size=4, explore_prob=0.5),
                 PairSampler([WeightedSource("toy", _toy_videos())]))
    tr.run(Path(out), progress=False)
    torch.save(tr.model.state_dict(), Path(out) / f"rank{rank}.pt")
    torch.distributed.destroy_process_group()


@pytest.mark.slow
def test_two_ranks_stay_in_sync_and_rank0_writes(tmp_path):
    mp.spawn(_worker, args=(2, free_port("tcp"), str(tmp_path)), nprocs=2, join=True)
    a = torch.load(tmp_path / "rank0.pt", weights_only=True)
    b = torch.load(tmp_path / "rank1.pt", weights_only=True)
    for k, v in a.items():
        if k.endswith(("running_mean", "running_var", "num_batches_tracked")):
            continue  # BatchNorm statistics are per rank (DDP broadcasts rank 0's at each forward)
        assert torch.equal(v, b[k]), k  # DDP averaged the gradients: identical weights on both ranks
    assert (tmp_path / "last.pth.tar").is_file() and (tmp_path / "history.json").is_file()
    log = (tmp_path / "train_log.jsonl").read_text().splitlines()
    assert len(log) == 2  # 16 samples / (batch 4 x 2 ranks) = 2 steps, logged by rank 0 only

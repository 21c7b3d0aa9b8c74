"""The epoch of a dataset that simulates its samples, shared with its DataLoader workers.

A DataLoader worker holds its own copy of the dataset, and with ``persistent_workers=True`` it
keeps that copy from epoch to epoch: a plain ``self.epoch`` set in the main process after the
workers started never reaches them, and every epoch would repeat the first. :class:`EpochDataset`
keeps the epoch in a 0-d tensor in shared memory (``Tensor.share_memory_``), which a worker
inherits (fork) or receives as the same shared storage (spawn: torch's multiprocessing pickler),
so :meth:`EpochDataset.set_epoch` before each epoch reaches every worker, as
``DistributedSampler.set_epoch`` does for a sampler.

>>> class Epochs(EpochDataset):
...     def __iter__(self):
...         yield self.epoch
>>> ds = Epochs()
>>> ds.set_epoch(3)
>>> list(ds)
[3]
"""

from __future__ import annotations

import operator

import torch
from torch.utils.data import IterableDataset


def whole_number(value, what: str) -> int:
    """``value`` as an int >= 0 (an int, a NumPy integer or a 0-d integer tensor); a float such as
    1.7 or a negative number is a ValueError naming ``what``."""
    try:
        number = operator.index(value)
    except TypeError:
        raise ValueError(f"{what} = {value!r} is invalid: an integer >= 0") from None
    if number < 0:
        raise ValueError(f"{what} = {value!r} is invalid: an integer >= 0")
    return number


class EpochDataset(IterableDataset):
    """An IterableDataset whose :attr:`epoch` (set by :meth:`set_epoch`) its DataLoader workers see."""

    def __init__(self):
        super().__init__()
        self._epoch = torch.zeros((), dtype=torch.int64).share_memory_()

    @property
    def epoch(self) -> int:
        """The epoch that iterating the dataset draws (0 until :meth:`set_epoch`)."""
        return int(self._epoch)

    #: the method that gives item ``i`` of an epoch (``batch``, ``image``): what ``ds[i]`` points to
    item_method = "batch"

    def __getitem__(self, index):
        raise TypeError(f"{type(self).__name__} is an iterable dataset (iterate it, or hand it to a DataLoader): "
                        f"item {index!r} of an epoch is ds.{self.item_method}({index!r}, epoch)")

    def set_epoch(self, epoch: int) -> None:
        """Draw ``epoch`` (an integer >= 0) from now on, in this process and in every DataLoader
        worker, persistent ones included: call it before each epoch's ``iter(loader)``."""
        self._epoch.fill_(whole_number(epoch, "epoch"))

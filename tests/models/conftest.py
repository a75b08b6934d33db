"""Small models on a shared 2-core machine: one intra-op thread is faster and fairer."""

import torch

torch.set_num_threads(1)

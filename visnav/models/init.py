"""Weight initialisation schemes (He-normal actor, Xavier-normal critic, biases 0.1)."""

from __future__ import annotations

import torch.nn as nn


def he_normal_(module: nn.Module, bias: float = 0.1) -> None:
    """He (Kaiming) normal init for every Linear/Conv in ``module``; biases set to ``bias``."""
    for m in module.modules():
        if isinstance(m, (nn.Linear, nn.Conv2d)):
            nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
            if m.bias is not None:
                nn.init.constant_(m.bias, bias)


def xavier_normal_(module: nn.Module, bias: float = 0.1) -> None:
    """Xavier (Glorot) normal init for every Linear/Conv in ``module``; biases set to ``bias``."""
    for m in module.modules():
        if isinstance(m, (nn.Linear, nn.Conv2d)):
            nn.init.xavier_normal_(m.weight)
            if m.bias is not None:
                nn.init.constant_(m.bias, bias)

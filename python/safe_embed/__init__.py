"""Python side of safe-embed.

* ``safe_embed.worker`` — the Gymnasium bridge worker the Rust binary drives over a binary
  protocol on stdin/stdout.
* ``safe_embed.reward`` — ``DesignedReward``, a Gymnasium wrapper that applies an exported
  ``reward.json`` so that agents from any library can train on the designed environment.
* ``safe_embed.metadrive`` — the paper's MetaDrive setup and reward functions (imports MetaDrive
  lazily).
* ``safe_embed.testing`` — tiny environments and a reference rollout used by the bridge's tests.
"""

__all__ = ["worker", "reward", "metadrive", "testing"]

"""Registration of the Gymnasium id ``lrmpc/CrowdNav-v0`` without importing Gymnasium eagerly.

Gymnasium 1.x has no plugin entry points (the ``gymnasium.envs`` entry-point group of gym 0.2x was
removed in 1.0), so a package registers its ids when it is imported. ``import lrmpc`` calls
:func:`register_when_gymnasium_loads`:

* if ``gymnasium`` is already imported, the id is registered at once;
* otherwise a one-shot import hook registers it right after ``gymnasium`` finishes importing, so
  ``import lrmpc`` stays cheap (no Gymnasium, numpy or simulator import) and both orders work::

      import gymnasium as gym, lrmpc           # or: import lrmpc, gymnasium as gym
      env = gym.make("lrmpc/CrowdNav-v0", scenario="obstacle-aware")

Registering only stores the entry point string ``lrmpc.sim.env:CrowdNavEnv``; the simulator is
imported when an environment is made.
"""

from __future__ import annotations

import sys

ENV_ID = "lrmpc/CrowdNav-v0"
ENTRY_POINT = "lrmpc.sim.env:CrowdNavEnv"


def register_envs() -> None:
    """Register ``lrmpc/CrowdNav-v0`` with Gymnasium (imports it; a no-op when already registered).

    Also imports ``gymnasium.utils.env_checker`` (small; Gymnasium does not import it itself), so that
    ``gym.utils.env_checker.check_env(env.unwrapped)`` works right after ``import gymnasium as gym, lrmpc``.
    """
    import gymnasium
    import gymnasium.utils.env_checker  # noqa: F401

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT)


class _RegisterAfterImport:
    """A meta-path finder (no ``importlib.abc`` import: it costs more than the rest of ``import lrmpc``)
    that finds ``gymnasium`` with the other finders and runs :func:`register_envs` once it is executed."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        _remove_hook()
        spec = next(
            (s for f in sys.meta_path if (s := f.find_spec(name, path, target)) is not None),
            None,
        )
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        exec_module = spec.loader.exec_module

        def exec_then_register(module):
            exec_module(module)
            register_envs()

        spec.loader.exec_module = exec_then_register  # the loader object belongs to this spec only
        return spec


_HOOK = _RegisterAfterImport()


def _remove_hook() -> None:
    if _HOOK in sys.meta_path:
        sys.meta_path.remove(_HOOK)


def register_when_gymnasium_loads() -> None:
    """Register now if Gymnasium is imported, else as soon as it is (idempotent)."""
    if "gymnasium" in sys.modules:
        register_envs()
    elif _HOOK not in sys.meta_path:
        sys.meta_path.insert(0, _HOOK)

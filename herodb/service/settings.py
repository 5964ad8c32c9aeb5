"""What the operator configures at server start (`herodb serve --config FILE`, TOML) and how a
client's ingest config is checked against it.

    [ingest.navigation]          # the operator's ingest defaults (any stage.param)
    verifier = "prior"

    [verifiers.gemini]           # named VLM endpoints a client may pick by name
    url = "https://example.com/v1"
    model = "gemini-2.5-pro"
    api_key_env = "HERODB_GEMINI_KEY"   # read from the server's environment, never sent
    timeout = 60.0

    [embedders]
    allowed = ["text:all-MiniLM-L6-v2"] # embedders a client may name (besides auto and none)

A client's config may set numbers, booleans and lists of the ingest stages; of the string
parameters only the choices below: `navigation.verifier` (prior, clip, none or a configured
verifier's name), `navigation.efficiency` (none, detour, kshell) and `embed.embedder` (auto,
none or an allowed embedder). It never names a URL, a file path or an environment variable.
"""
from __future__ import annotations

import os
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from herodb.embed.registry import DEFAULT_TEXT_EMBEDDER
from herodb.errors import InvalidArgument, PermissionDenied

BUILTIN_VERIFIERS = ("prior", "clip", "none")
EFFICIENCY = ("none", "detour", "kshell")


@dataclass(frozen=True)
class Endpoint:
    """A VLM verifier endpoint the operator configured."""

    url: str
    model: str
    api_key_env: str = ""
    timeout: float = 60.0


@dataclass(frozen=True)
class ServiceSettings:
    ingest: dict[str, dict[str, Any]] = field(default_factory=dict)
    verifiers: dict[str, Endpoint] = field(default_factory=dict)
    embedders: tuple[str, ...] = (DEFAULT_TEXT_EMBEDDER,)

    @classmethod
    def load(cls, path: str | Path | None) -> "ServiceSettings":
        if path is None:
            return cls()
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text())
        except OSError as exc:
            raise InvalidArgument(f"cannot read the server config: {exc.strerror}",
                                  path=str(p)) from None
        except tomllib.TOMLDecodeError as exc:
            raise InvalidArgument(f"cannot parse the server config: {exc}",
                                  path=str(p)) from None
        unknown = set(data) - {"ingest", "verifiers", "embedders"}
        if unknown:
            raise InvalidArgument(f"unknown section(s) {sorted(unknown)}; sections: ingest, "
                                  "verifiers, embedders", path=str(p))
        verifiers = {}
        for name, entry in data.get("verifiers", {}).items():
            if name in BUILTIN_VERIFIERS or name == "vlm":
                raise InvalidArgument(f"verifier name {name!r} is reserved", path=str(p),
                                      field=f"verifiers.{name}")
            try:
                verifiers[name] = Endpoint(**entry)
            except TypeError as exc:
                raise InvalidArgument(f"expected url, model, api_key_env, timeout: {exc}",
                                      path=str(p), field=f"verifiers.{name}") from None
        allowed = data.get("embedders", {}).get("allowed", [DEFAULT_TEXT_EMBEDDER])
        settings = cls(data.get("ingest", {}), verifiers, tuple(str(e) for e in allowed))
        settings.ingest_config(None)   # the operator's own defaults must load
        return settings

    def ingest_config(self, client: dict | None):
        """The operator's ingest config with the client's checked overrides applied."""
        from ingest.config import from_dict
        cfg = from_dict(self.ingest)
        overrides = dict(client or {})
        for stage, values in overrides.items():
            if not isinstance(values, dict):
                raise InvalidArgument("expected a table of parameters", field=f"config.{stage}")
        choices = {stage: dict(values) for stage, values in overrides.items()}
        verifier = choices.get("navigation", {}).pop("verifier", None)
        self._check_strings(cfg, choices)
        for stage, values in choices.items():
            for name, value in values.items():
                checked = from_dict({stage: {name: value}})   # type-checks, names the field
                setattr(getattr(cfg, stage), name, getattr(getattr(checked, stage), name))
        if verifier is not None:
            self._pick_verifier(cfg.navigation, verifier)
        return cfg

    def _check_strings(self, cfg, choices: dict[str, dict[str, Any]]) -> None:
        allowed = {("navigation", "efficiency"): EFFICIENCY,
                   ("embed", "embedder"): ("auto", "none", *self.embedders)}
        for stage, values in choices.items():
            section = getattr(cfg, stage, None)
            if section is None:
                continue   # from_dict names the unknown stage
            hints = typing.get_type_hints(type(section))
            for name, value in values.items():
                if hints.get(name) is not str:
                    continue
                options = allowed.get((stage, name))
                if options is None:
                    raise PermissionDenied(f"config.{stage}.{name} is set by the server's "
                                           "operator, not by clients")
                if value not in options:
                    raise PermissionDenied(f"config.{stage}.{name} must be one of "
                                           f"{', '.join(options)}; got {value!r}")

    def _pick_verifier(self, nav, name: object) -> None:
        if name in BUILTIN_VERIFIERS:
            nav.verifier = name
            return
        endpoint = self.verifiers.get(name) if isinstance(name, str) else None
        if endpoint is None:
            raise PermissionDenied(
                f"config.navigation.verifier must be one of "
                f"{', '.join((*BUILTIN_VERIFIERS, *sorted(self.verifiers)))}; got {name!r}")
        nav.verifier, nav.vlm_url, nav.vlm_model = "vlm", endpoint.url, endpoint.model
        nav.vlm_api_key_env, nav.vlm_timeout = endpoint.api_key_env, float(endpoint.timeout)

    def public(self) -> dict[str, Any]:
        """What clients may know: the choices, not the endpoints or key names."""
        return {"verifiers": [*BUILTIN_VERIFIERS, *sorted(self.verifiers)],
                "embedders": ["auto", "none", *self.embedders]}


def resolve_ingest_path(root: Path | None, requested: str) -> str:
    """A client's server-side source: a `synthetic:` spec (reads no file) or a path under the
    operator's ingest root. Nothing outside the root is looked at, so a refusal says nothing
    about what exists there."""
    if requested.startswith("synthetic:"):
        return requested
    if root is None:
        raise PermissionDenied("this server ingests no server-side paths (it was started "
                               "without --ingest-root); stream frames with IngestFrames")
    p = Path(requested)
    target = (root / p) if not p.is_absolute() else p
    real_root = root.resolve()
    real = Path(os.path.realpath(target))   # symlinks inside the root resolved too
    if real != real_root and real_root not in real.parents:
        raise PermissionDenied("the path is outside the server's ingest root")
    return str(real)

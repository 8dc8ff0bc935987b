"""MAVLink signing: the keys in use and their rejections; admin-only key generation/rotation.

Keys never leave the store: the API names them by fingerprint (first 8 hex of SHA-256).
A new or rotated key is written to the store the GCS was started with (``--signing-keys``);
the GCS, companion and SITL all read the store at start, so the new key takes effect when
the three are restarted (``restart_required``): a link never switches keys mid-flight.
With ``keyed_only`` the view also lists the sysids without a key whose frames were dropped
(``unknown``), by reason (``unsigned``, ``unknown_key``).
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Body, Path
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict

from ecoswarm_common.keys import KeyStore, KeyStoreError
from gcs.api.deps import AdminUser, HubDep, SessionsDep, SettingsDep, ViewerUser
from gcs.audit import record
from gcs.core.config import Settings
from gcs.core.errors import Conflict

router = APIRouter(prefix="/signing", tags=["signing"])
SysId = Annotated[int, Path(ge=1, le=254)]


class KeyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    action: Literal["generate", "rotate"] = "generate"


class KeyOut(BaseModel):
    sysid: int
    fingerprint: str  # of the key now in the store
    active_fingerprint: str | None  # of the key this GCS signs and verifies with
    restart_required: bool


class VehicleSigningOut(BaseModel):
    sysid: int
    active_fingerprint: str | None
    stored_fingerprint: str | None
    rejected: dict[str, int]


class UnknownSysidOut(BaseModel):
    sysid: int
    rejected: dict[str, int]  # "unsigned", "unknown_key" -> frames dropped
    total: int


class SigningOut(BaseModel):
    enabled: bool
    keyed_only: bool
    vehicles: list[VehicleSigningOut]
    unknown: list[UnknownSysidOut]  # keyed-only: sysids without a key, rejected


def _store(settings: Settings) -> KeyStore:
    if settings.signing_keys is None:
        raise Conflict("signing is off: start the GCS with --signing-keys DIR "
                       "(or ECOSWARM_GCS_SIGNING_KEYS)")
    return KeyStore(settings.signing_keys)


@router.get("", response_model=SigningOut)
async def signing(_: ViewerUser, hub: HubDep, settings: SettingsDep) -> SigningOut:
    stored = {}
    if settings.signing_keys is not None:
        try:
            infos = await run_in_threadpool(_store(settings).list)
        except KeyStoreError as exc:
            raise Conflict(f"key store: {exc}") from None
        stored = {k.sysid: k.fingerprint for k in infos}
    sysids = sorted(set(stored) | set(hub.signing_keys) | set(hub.signing_rejected))
    out = []
    for s in sysids:
        view = hub.signing_view(s)
        out.append(VehicleSigningOut(sysid=s, active_fingerprint=view["fingerprint"],
                                     stored_fingerprint=stored.get(s), rejected=view["rejected"]))
    unknown = [UnknownSysidOut(sysid=u["sysid"], rejected=u["rejected"], total=u["total"])
               for u in hub.unknown_view()]
    return SigningOut(enabled=bool(hub.signing_keys), keyed_only=hub.keyed_only, vehicles=out,
                      unknown=unknown)


@router.post("/keys/{sysid}", response_model=KeyOut)
async def new_key(sysid: SysId, user: AdminUser, hub: HubDep, settings: SettingsDep,
                  sessions: SessionsDep,
                  body: Annotated[KeyIn | None, Body()] = None) -> KeyOut:
    """Generate (default; 409 if the vehicle has a key) or rotate the key of ``sysid``."""
    body = body or KeyIn()
    store = _store(settings)
    action = f"signing.{body.action}"
    try:
        write = store.generate if body.action == "generate" else store.rotate
        fp = await run_in_threadpool(write, sysid)
    except KeyStoreError as exc:
        await run_in_threadpool(record, sessions, user.username, action, f"vehicle {sysid}",
                                {}, "conflict", str(exc))
        raise Conflict(f"vehicle {sysid}: {exc}", field="action") from None
    await run_in_threadpool(record, sessions, user.username, action, f"vehicle {sysid}",
                            {"fingerprint": fp}, "ok", f"key {fp} stored")
    active = hub.signing_view(sysid)["fingerprint"]
    return KeyOut(sysid=sysid, fingerprint=fp, active_fingerprint=active,
                  restart_required=active != fp)

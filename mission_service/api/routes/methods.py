"""Methods: the search methods the service plans runs with (what the dashboard offers)."""

from __future__ import annotations

from fastapi import APIRouter

from mission_service.api.deps import LimitDep, OffsetDep
from mission_service.planning.episode import METHOD_LABELS, METHODS, method_eid
from mission_service.schemas.runs import MethodsPublic

router = APIRouter(prefix="/methods", tags=["methods"])


@router.get("", response_model=MethodsPublic, summary="List the search methods of runs, with the EID each plans on")
def list_methods(offset: OffsetDep = 0, limit: LimitDep = 100) -> dict:
    data = [{"name": m, "label": METHOD_LABELS[m], "eid": method_eid(m)} for m in METHODS]
    return {"data": data[offset : offset + limit], "count": len(data), "offset": offset, "limit": limit}

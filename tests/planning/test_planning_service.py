"""The planning service over real Zenoh sessions on loopback."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from runtime import RemoteError
from runtime.testing import node_pair, running
from services.planning.messages import PlanReply, PlanRequest
from services.planning.service import PlanningConfig, PlanningService

pytestmark = pytest.mark.timeout(30)

EXAMPLE = Path(__file__).resolve().parents[2] / "configs/blueprints/ugv_example.txt"


def test_plan_rpc_answers_a_blueprint_and_reports_bad_ones() -> None:
    async def go() -> None:
        async with node_pair() as (server, client):
            async with running(PlanningService, PlanningConfig(), server):
                await asyncio.sleep(0.3)
                key = client.key("planning/rpc/plan")
                assert key == "bw/ugv/planning/rpc/plan"
                text = EXAMPLE.read_text()
                reply = await client.call(key, PlanRequest(blueprint=text), PlanReply, timeout=5)
                assert reply.method == "optimal"
                assert reply.stands == pytest.approx([0.825, 1.275, 2.925])
                assert (reply.B, reply.storage_moves) == (3, 24)
                assert sum(len(s.bricks) for s in reply.per_stand) == 35
                greedy = await client.call(
                    key, PlanRequest(blueprint=text, greedy=True), PlanReply, timeout=5
                )
                assert greedy.method == "greedy" and greedy.B >= reply.B
                with pytest.raises(RemoteError) as err:
                    await client.call(
                        key, PlanRequest(blueprint="R R X\n", source="bp.txt"), PlanReply
                    )
                assert err.value.kind == "BlueprintError"
                assert "bp.txt:1:5: unknown brick token 'X'" in str(err.value)

    asyncio.run(go())

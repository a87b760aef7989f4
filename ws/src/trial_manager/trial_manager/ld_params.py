"""The trial manager's calls to the LD nodes' parameter services (``/robot_<k>/ld_node/...``).

A goal with parameters sets them on every robot before the trial; a goal without them runs with the
nodes' own, which are read for the record.
"""
from __future__ import annotations

import dataclasses
from typing import Any

from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node

from flocking_core.ld.params import PARAM_NAMES, LDParams
from flocking_core.trial.spec import TrialSpec
from flocking_ros.adapter import parameter_messages, values_from_parameters

from .errors import TrialError
from .waiting import SteadyWait

SERVICES = {"set_parameters": SetParameters, "get_parameters": GetParameters}


class LdNodeParameters:
    """Clients of the robots' ``set_parameters``/``get_parameters`` services on ``node``.

    The clients of robots 0..robots-1 are made at once (so they are matched before the first trial),
    in ``group`` (awaited inside callbacks, they must answer in a group of their own).
    """

    def __init__(self, node: Node, group: CallbackGroup, wait: SteadyWait, robots: int) -> None:
        self.node = node
        self.group = group
        self.wait = wait
        self.clients: dict[tuple[str, int], Any] = {}
        for k in range(robots):
            for service in SERVICES:
                self.client(service, k)

    def client(self, service: str, k: int) -> Any:
        """Return the client of robot ``k``'s LD node ``set_parameters`` or ``get_parameters`` service."""
        key = (service, k)
        if key not in self.clients:
            self.clients[key] = self.node.create_client(SERVICES[service], f"/robot_{k}/ld_node/{service}",
                                                        callback_group=self.group)
        return self.clients[key]

    async def call(self, service: str, request: Any, robots: int) -> list[Any]:
        """Call one parameter service on robots 0..robots-1 at once; their answers (raises TrialError)."""
        clients = []
        for k in range(robots):
            client = self.client(service, k)
            if not await self.wait.service_ready(client):
                raise TrialError(f"LD node of robot {k} is not available (/robot_{k}/ld_node/{service})")
            clients.append(client)
        try:
            return await self.wait.call(clients, request)
        except TimeoutError as error:
            raise TrialError(f"an LD node does not answer: {error}") from None

    async def set(self, params: LDParams, robots: int) -> None:
        """Set ``params`` on robots 0..robots-1; raises TrialError with the first refusal."""
        request = SetParameters.Request(parameters=parameter_messages(params.as_dict()))
        for k, answer in enumerate(await self.call("set_parameters", request, robots)):
            bad = [r.reason for r in answer.results if not r.successful]
            if bad:
                raise TrialError(f"robot {k} refused the LD parameters: {bad[0]}")

    async def read(self, spec: TrialSpec, robots: int) -> tuple[TrialSpec, dict[str, Any]]:
        """Read the nodes' own parameters: ``spec`` with them and the record's ``params`` entries.

        Unanimous nodes give ``params`` (and the spec runs with them); otherwise ``params`` is None and
        ``params_by_robot`` lists each robot's. Raises ValueError when a node has one unset.
        """
        request = GetParameters.Request(names=list(PARAM_NAMES))
        answers = await self.call("get_parameters", request, robots)
        by_robot = [values_from_parameters(PARAM_NAMES, answer.values) for answer in answers]
        if all(p == by_robot[0] for p in by_robot):
            spec = dataclasses.replace(spec, params=LDParams.from_mapping(by_robot[0]))
            return spec, {"params_source": "nodes", "params": by_robot[0]}
        return spec, {"params_source": "nodes", "params": None, "params_by_robot": by_robot}

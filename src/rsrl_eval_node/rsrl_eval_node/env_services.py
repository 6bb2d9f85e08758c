"""The env node's parameter (any double parameter: the swept one) and reset services as a sweep_driver.EnvServices (rclpy clients).

Each call returns at once; its future's done-callback hands the answer on as plain values.
"""
from __future__ import annotations

from typing import Callable, Dict, Optional

from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter

from rsrl_msgs.srv import Reset

PARAMETER_DOUBLE = 3   # rcl_interfaces/msg/ParameterType


PARAMETER_NOT_SET = 0


def _set_request(name: str, value: float) -> SetParameters.Request:
    return SetParameters.Request(parameters=[
        Parameter(name, Parameter.Type.DOUBLE, float(value)).to_parameter_msg()])


class EnvServiceClients:
    """sweep_driver.EnvServices over rclpy clients: futures turned into plain callbacks."""

    def __init__(self, set_client, get_client, reset_client):
        self.set_client, self.get_client, self.reset_client = set_client, get_client, reset_client
        self.set_service_name = set_client.service_name
        self.reset_service_name = reset_client.service_name

    def ready(self) -> bool:
        return self.set_client.service_is_ready()

    def get_parameter(self, name: str, done: Callable[[Optional[float], bool], None]) -> None:
        def answered(future):
            result = future.result() if future.exception() is None else None
            if result is not None and result.values and result.values[0].type == PARAMETER_DOUBLE:
                done(float(result.values[0].double_value), False)
            else:   # NOT_SET: rclpy's answer for a parameter the node has not declared
                done(None, result is not None and (
                    not result.values or result.values[0].type == PARAMETER_NOT_SET))
        self.get_client.call_async(GetParameters.Request(names=[name])).add_done_callback(answered)

    def set_parameter(self, name: str, value: float,
                      done: Callable[[Optional[str], Optional[str]], None]) -> None:
        def answered(future):
            error = future.exception()
            if error is not None:
                done(str(error), None)
                return
            results = future.result().results
            if not results or not results[0].successful:
                done(None, results[0].reason if results else "no result in the response")
                return
            done(None, None)
        self.set_client.call_async(_set_request(name, value)).add_done_callback(answered)

    def reset(self, seed: int, done: Callable[[Optional[str], int, Dict[int, int]], None]) -> None:
        def answered(future):
            error = future.exception()
            response = future.result() if error is None else None
            if response is None or not response.success:
                done(f"{error or (response.message if response is not None else 'no answer')}", 0, {})
                return
            first = dict(enumerate(int(e) for e in response.episodes)) or {0: int(response.episode)}
            done(None, int(response.run_id), first)
        self.reset_client.call_async(Reset.Request(use_seed=True, seed=seed)).add_done_callback(answered)

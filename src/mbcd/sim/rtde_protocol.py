"""The RTDE protocol, version 2, as the virtual UR controller speaks it (:mod:`mbcd.sim.rtde_server`):
package types, the variable table (:data:`OUTPUTS`, :data:`INPUTS`: name -> (RTDE type, getter
of a :class:`Frame`)), the package and text-message framing, the :class:`Frame` a data package
is made of, and the output :class:`Recipe` that packs it. Units are SI (rad, rad/s, A, N*m, s)."""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

PROTOCOL_VERSION = 2
CONTROLLER_VERSION = (5, 11, 0, 108318)
DEFAULT_PORT = 30004
#: s between the listener thread's checks for a shutdown
LISTEN_POLL = 0.1

V_REQUEST_PROTOCOL_VERSION = ord("V")
V_GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

#: RTDE type -> struct format (big-endian, without the leading '>')
FORMATS = {"BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
           "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I"}
#: text message warning levels (v2)
EXCEPTION, ERROR, WARNING, INFO = 0, 1, 2, 3

ROBOT_MODE_RUNNING, SAFETY_MODE_NORMAL, RUNTIME_PLAYING, JOINT_MODE_RUNNING = 7, 1, 2, 253


def _outputs() -> dict:
    """name -> (RTDE type, value(frame)) of every output variable; ``frame`` is a
    :class:`Frame` (the current sample, the server's registers)."""
    z6, z3 = (0.0,) * 6, (0.0,) * 3

    def vec(attr):
        return lambda f: tuple(getattr(f, attr).tolist())

    def const(v):
        return lambda f: v

    out = {
        "timestamp": ("DOUBLE", lambda f: f.t),
        "actual_q": ("VECTOR6D", vec("q")), "actual_qd": ("VECTOR6D", vec("qd")),
        "actual_current": ("VECTOR6D", vec("current")), "target_current": ("VECTOR6D", vec("i_target")),
        "target_moment": ("VECTOR6D", vec("tau_target")), "target_q": ("VECTOR6D", vec("q_ref")),
        "target_qd": ("VECTOR6D", vec("qd_ref")), "target_qdd": ("VECTOR6D", vec("qdd_ref")),
        "actual_current_as_torque": ("VECTOR6D", vec("current_torque")),
        "joint_control_output": ("VECTOR6D", vec("current")),
        "actual_TCP_pose": ("VECTOR6D", lambda f: f.tcp_pose()),
        "target_TCP_pose": ("VECTOR6D", lambda f: f.tcp_pose()),
        "actual_TCP_speed": ("VECTOR6D", const(z6)), "target_TCP_speed": ("VECTOR6D", const(z6)),
        "actual_TCP_force": ("VECTOR6D", lambda f: (*f.force.tolist(), 0.0, 0.0, 0.0)),
        "ft_raw_wrench": ("VECTOR6D", lambda f: (*f.force.tolist(), 0.0, 0.0, 0.0)),
        "joint_temperatures": ("VECTOR6D", const((30.0,) * 6)),
        "actual_joint_voltage": ("VECTOR6D", const((48.0,) * 6)),
        "actual_execution_time": ("DOUBLE", const(0.05)),
        "robot_mode": ("INT32", const(ROBOT_MODE_RUNNING)),
        "joint_mode": ("VECTOR6INT32", const((JOINT_MODE_RUNNING,) * 6)),
        "safety_mode": ("INT32", const(SAFETY_MODE_NORMAL)), "safety_status": ("INT32", const(SAFETY_MODE_NORMAL)),
        "actual_tool_accelerometer": ("VECTOR3D", const((0.0, 0.0, 9.81))),
        "speed_scaling": ("DOUBLE", const(1.0)), "target_speed_fraction": ("DOUBLE", const(1.0)),
        "actual_momentum": ("DOUBLE", const(0.0)), "actual_main_voltage": ("DOUBLE", const(48.0)),
        "actual_robot_voltage": ("DOUBLE", const(48.0)),
        "actual_robot_current": ("DOUBLE", lambda f: float(np.abs(f.current).sum()) * 0.1),
        "actual_digital_input_bits": ("UINT64", const(0)), "actual_digital_output_bits": ("UINT64", const(0)),
        "runtime_state": ("UINT32", const(RUNTIME_PLAYING)),
        "robot_status_bits": ("UINT32", const(0b0011)),  # power on, program running
        "safety_status_bits": ("UINT32", const(0b1)),  # normal mode
        "analog_io_types": ("UINT32", const(0)), "tool_analog_input_types": ("UINT32", const(0)),
        "standard_analog_input0": ("DOUBLE", const(0.0)), "standard_analog_input1": ("DOUBLE", const(0.0)),
        "standard_analog_output0": ("DOUBLE", const(0.0)), "standard_analog_output1": ("DOUBLE", const(0.0)),
        "io_current": ("DOUBLE", const(0.0)), "tool_mode": ("UINT32", const(0)),
        "tool_analog_input0": ("DOUBLE", const(0.0)), "tool_analog_input1": ("DOUBLE", const(0.0)),
        "tool_output_voltage": ("INT32", const(0)), "tool_output_current": ("DOUBLE", const(0.0)),
        "tool_temperature": ("DOUBLE", const(30.0)), "tcp_force_scalar": ("DOUBLE", lambda f: float(np.linalg.norm(f.force))),
        "payload": ("DOUBLE", lambda f: f.payload_mass), "payload_cog": ("VECTOR3D", const(z3)),
        "payload_inertia": ("VECTOR6D", const(z6)), "script_control_line": ("UINT32", const(0)),
        "elbow_position": ("VECTOR3D", const(z3)), "elbow_velocity": ("VECTOR3D", const(z3)),
        "output_bit_registers0_to_31": ("UINT32", lambda f: f.reg("input_bit_registers0_to_31", 0)),
        "output_bit_registers32_to_63": ("UINT32", lambda f: f.reg("input_bit_registers32_to_63", 0)),
    }
    for k in range(64, 128):
        out[f"output_bit_register_{k}"] = ("BOOL", lambda f, k=k: f.reg(f"input_bit_register_{k}", False))
    for k in range(48):
        out[f"output_int_register_{k}"] = ("INT32", lambda f, k=k: f.reg(f"input_int_register_{k}", 0))
        out[f"output_double_register_{k}"] = ("DOUBLE", lambda f, k=k: f.reg(f"input_double_register_{k}", 0.0))
        out[f"input_int_register_{k}"] = ("INT32", lambda f, k=k: f.reg(f"input_int_register_{k}", 0))
        out[f"input_double_register_{k}"] = ("DOUBLE", lambda f, k=k: f.reg(f"input_double_register_{k}", 0.0))
    return out


def _inputs() -> dict:
    """name -> RTDE type of every input variable a client may set up."""
    out = {"speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
           "standard_digital_output_mask": "UINT8", "standard_digital_output": "UINT8",
           "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
           "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
           "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
           "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
           "input_bit_registers0_to_31": "UINT32", "input_bit_registers32_to_63": "UINT32",
           "external_force_torque": "VECTOR6D"}
    for k in range(64, 128):
        out[f"input_bit_register_{k}"] = "BOOL"
    for k in range(48):
        out[f"input_int_register_{k}"] = "INT32"
        out[f"input_double_register_{k}"] = "DOUBLE"
    return out


OUTPUTS = _outputs()
INPUTS = _inputs()


def package(ptype: int, payload: bytes = b"") -> bytes:
    """One RTDE package: uint16 size (header included), uint8 type, payload."""
    return struct.pack(">HB", len(payload) + 3, ptype) + payload


def text_message(message: str, level: int = ERROR, source: str = "mbcd") -> bytes:
    """A v2 text message package (uint8 length + message, uint8 length + source, uint8 level)."""
    m, s = message.encode()[:255], source.encode()[:255]
    return package(TEXT_MESSAGE, bytes([len(m)]) + m + bytes([len(s)]) + s + bytes([level]))


@dataclass
class Frame:
    """What one data package is made of: the sample's values (numpy arrays, SI units) and
    access to the server's registers and the stepper's scene."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    current: np.ndarray
    i_target: np.ndarray
    tau_target: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    current_torque: np.ndarray
    force: np.ndarray
    tau_ext: np.ndarray
    collision: bool
    payload_mass: float = 0.0
    registers: dict = field(default_factory=dict)
    pose: tuple = (0.0,) * 6

    def reg(self, name: str, default):
        return self.registers.get(name, default)

    def tcp_pose(self) -> tuple:
        return self.pose


class Recipe:
    """An output recipe: variable names, their types and the packer of a data package."""

    def __init__(self, rid: int, names: list, every: int):
        self.id, self.names, self.every = rid, names, every
        self.types = [OUTPUTS[n][0] for n in names]
        self.getters = [OUTPUTS[n][1] for n in names]
        self._struct = struct.Struct(">B" + "".join(FORMATS[t] for t in self.types))

    def pack(self, frame: Frame) -> bytes:
        vals = [self.id]
        for g, t in zip(self.getters, self.types):
            v = g(frame)
            if t.startswith("VECTOR"):
                vals.extend(v)
            else:
                vals.append(v)
        return package(DATA_PACKAGE, self._struct.pack(*vals))

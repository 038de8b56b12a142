"""corpet_cosim: co-simulation of networked multi-agent control.

A SimPy discrete-event kernel runs the network (asynchronous sampling, periodic
event-triggered transmissions, latency, loss, actuator delay) while each follower's
plant is an FMI 2.0 FMU stepped by FMPy between events. Implements the paper
*Nonlinear Cooperative Output Regulation with Input Delay Compensation*.
"""

__version__ = "0.1.0"

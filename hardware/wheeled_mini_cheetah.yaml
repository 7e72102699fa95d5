# The wheeled Mini Cheetah's drives (hardware/config.py documents every field and the unit
# conversions). Limits are the URDF's unless a joint tightens them here. The joint PD gains
# are not repeated here: the drives get the `gains:` of models/<robot>/controller.yaml, the
# same the simulated plant uses.
robot: wheeled_mini_cheetah
loop_rate_hz: 500.0     # estimator and WBIC rate (thesis 4.1, 5.5)
realtime_rate: 1.0
host_id: 0              # the motor controllers reply to id 0 (CAN_MASTER in their firmware)
# One CAN bus per leg, as on the Mini Cheetah's SPIne boards: three leg motor controllers
# (ids 1-3, replies on 0) and the wheel's ODrive axis (node 4: frame ids 0x080-0x09F).
buses:
  can0: {channel: can0, interface: socketcan, bitrate: 1000000}
  can1: {channel: can1, interface: socketcan, bitrate: 1000000}
  can2: {channel: can2, interface: socketcan, bitrate: 1000000}
  can3: {channel: can3, interface: socketcan, bitrate: 1000000}
# Firmware default field ranges of the motor controllers (bgkatz/motorcontrol); the drives
# report at their 6:1 gearbox output, so the knee adds its 1.555 belt (9.33 / 6, the URDF).
motor_ranges: {p: [-12.5, 12.5], v: [-65.0, 65.0], kp: [0.0, 500.0], kd: [0.0, 5.0], t: [-18.0, 18.0]}
# The ODrives must stream Get_Encoder_Estimates every 2 ms (encoder_rate_ms, set with
# odrivetool): the watchdog hears the wheels through it.
# Directions mirror left and right legs; TO VERIFY on the robot before the first power-up,
# together with the zero offsets (all 0: the drives are zeroed in the URDF's zero pose).
joints:
  # FR leg on can0
  - {joint: FR_abad, driver: mini_cheetah, bus: can0, id: 1, direction: -1}
  - {joint: FR_hip, driver: mini_cheetah, bus: can0, id: 2, direction: -1}
  - {joint: FR_knee, driver: mini_cheetah, bus: can0, id: 3, direction: -1, gear_ratio: 1.555}
  - {joint: FR_wheel, driver: odrive, bus: can0, id: 4, direction: -1}
  # FL leg on can1
  - {joint: FL_abad, driver: mini_cheetah, bus: can1, id: 1, direction: -1}
  - {joint: FL_hip, driver: mini_cheetah, bus: can1, id: 2, direction: 1}
  - {joint: FL_knee, driver: mini_cheetah, bus: can1, id: 3, direction: 1, gear_ratio: 1.555}
  - {joint: FL_wheel, driver: odrive, bus: can1, id: 4, direction: 1}
  # HR leg on can2
  - {joint: HR_abad, driver: mini_cheetah, bus: can2, id: 1, direction: 1}
  - {joint: HR_hip, driver: mini_cheetah, bus: can2, id: 2, direction: -1}
  - {joint: HR_knee, driver: mini_cheetah, bus: can2, id: 3, direction: -1, gear_ratio: 1.555}
  - {joint: HR_wheel, driver: odrive, bus: can2, id: 4, direction: -1}
  # HL leg on can3
  - {joint: HL_abad, driver: mini_cheetah, bus: can3, id: 1, direction: 1}
  - {joint: HL_hip, driver: mini_cheetah, bus: can3, id: 2, direction: 1}
  - {joint: HL_knee, driver: mini_cheetah, bus: can3, id: 3, direction: 1, gear_ratio: 1.555}
  - {joint: HL_wheel, driver: odrive, bus: can3, id: 4, direction: 1}
# 3DM-GX5 over USB serial; with --bus virtual the simulated robot's IMU replaces it.
imu: {driver: microstrain_mip, port: /dev/ttyACM0, baudrate: 921600}
safety:
  motor_timeout: 0.02        # s; the issue's 20 ms
  imu_timeout: 0.02
  startup_timeout: 0.5
  max_missed_deadlines: 5
  deadline_slack: 1.0        # periods: a tick is late when it starts after its slot is over
  damping_kd: 1.0
  wheel_damping_kd: 0.2
  shutdown_damping: 0.5
  # The drives' own timeouts (config.py says how each firmware is programmed; TO SET on every
  # drive before the first power-up): ODrive axis watchdog, Mini Cheetah CAN_TIMEOUT 4000 cycles.
  odrive_watchdog_timeout: 0.1
  mini_cheetah_can_timeout: 0.1
# The loop's scheduling on the robot (not on the virtual bus): SCHED_FIFO when permitted
# (CAP_SYS_NICE or `ulimit -r`), else a warning in the run summary; cpus: e.g. an isolcpus core.
# cpu_wakeup_latency_us: 0 holds idle CPUs in polling idle while the loop runs (cyclictest's
# default). Measured on the 2-core development VM, idle, an empty loop at SCHED_FIFO 80 for 30 s
# (`--latency-check 30`): 18 deadline misses and a wake-up 8.4 ms late without it, 0 and 1.6 ms
# with it. It costs idle power, not other tasks' CPU time: a CPU polls only when nothing else wants to run.
realtime: {fifo_priority: 80, cpus: [], cpu_wakeup_latency_us: 0}
virtual:
  latency: 0.0003            # s, command -> reply (a 1 Mbit/s frame is ~0.13 ms on the wire)
  drop_rate: 0.0
  position_noise: 0.0005
  velocity_noise: 0.01
  torque_noise: 0.05
  # The simulated robot's plant: a scenario's `plant:` section, the same keys and defaults.
  # The tires' collision geometry (models/wheeled_mini_cheetah/README.md): the spheroid, not the
  # scenarios' hull, because the robot's process must keep up with the wall clock on this 2-core
  # machine beside the loop and the MPC worker, and the spheroid is within issue 10's accuracy
  # (0.44 mm in height, 1.0 mm as a point over the abad range, none over a revolution). It costs
  # the robot 0.54 s of CPU per robot second lying limp against the hull's 0.61, 0.71-0.78 against
  # 0.75-0.84 with the trotting controller's traffic, and it kept up through 4 of 4 12 s budget runs
  # (hardware_bench --budget) against the hull's 1 of 4 (2026-12-15, machine load 2.3-7.9).
  plant: {time_step: 0.001, tire_collision: spheroid}   # s: 1 kHz
  seed: 0
  # --bus virtual: the robot's own process, its CAN links (udp_multicast here; socketcan on
  # vcan0..3 where the kernel has vcan) and its priority: the physics (~0.75 s CPU per second)
  # must not fall behind the controller it serves, or its late replies trip the watchdog.
  interface: udp_multicast
  fifo_priority: 70
# A scenario's `estimator:` section, the same keys (and `controller:`, overrides of
# models/<robot>/controller.yaml, would be a scenario's too). The shadow beside the selected variant
# is diagnostics only; stand/hold runs keep it, trot_then_drive.yaml takes it off the 500 Hz path.
estimator: {variant: wheel_aware, shadow: true}

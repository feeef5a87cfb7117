# Status of the simulator node (/sim/status): how it runs and what it did
# with the effort commands it received. Published every status_period of wall
# time, and at once when a command is refused or clipped (at most every
# report_period).

uint8 MODE_LOCKSTEP=0               # each publish period waits for the command stamped with that state's time
uint8 MODE_REALTIME=1               # paced by the wall clock; the latest accepted command is held (zero-order hold)

# Why commands were refused: indices into commands_refused.
uint8 REFUSED_LENGTH=0              # name and effort differ in length, or not every actuated joint is named
uint8 REFUSED_UNKNOWN_NAME=1        # a name that is no joint of the robot
uint8 REFUSED_DUPLICATE_NAME=2      # a joint named twice
uint8 REFUSED_NON_FINITE=3          # an effort is NaN or inf
uint8 REFUSED_PASSIVE_JOINT=4       # a non-zero effort for a passive joint (it is never applied)
uint8 REFUSED_STAMP=5               # lockstep: stamped later than the state the simulator waits on
uint8 REFUSED_COUNT=6               # number of refusal reasons (size of commands_refused)

std_msgs/Header header              # [-] stamp: sim time of the current state; frame_id: the robot's root link
uint8 mode                          # [-] one of MODE_*
uint64 steps                        # [1] physics steps integrated since the node started
float64 physics_step                # [s] integration step (Pinocchio RK4)
float64 publish_period              # [s] period of /joint_states and /clock; in lockstep, the time advanced per command
bool waiting_for_command            # [-] lockstep: the current state is published and its command has not arrived
float64 waiting_time                # [s] wall-clock time spent so far waiting for the current command
float64 real_time_factor            # [1] sim time advanced per wall-clock second since the previous status
float64 step_compute_time           # [s] mean CPU time (of the node's thread) per publish period since the previous status, from taking the command to /joint_states and /clock sent: checks, integration, publishing
float64 cycle_compute_time          # [s] the same for the whole period's work, markers and status included
uint64 commands_accepted            # [1] commands applied (after clipping)
uint64 commands_stale               # [1] lockstep: well-formed commands for an earlier state, ignored
uint64[] commands_refused           # [1] refused commands per REFUSED_* reason (REFUSED_COUNT entries)
uint64 commands_clipped             # [1] accepted commands with at least one effort beyond its limit
string last_refusal                 # [-] why the last refused command was refused (empty: none yet)
string[] joint_names                # [-] joint order of the arrays below
float64[] effort_requested          # [N m] the last accepted command per joint, before clipping (0 on passive joints)
float64[] effort                    # [N m] the torque being applied per joint (clipped; exactly 0 on passive joints)
bool[] clipped                      # [-] per joint: the last accepted command was clipped there
float64[] torque_limits             # [N m] per joint, 0 on passive joints
uint64 resets                       # [1] resets done through the reset service
float64 command_age_max             # [s] realtime: the oldest the applied command was (sim time since it arrived) over the periods integrated since the previous status; a controller that answers every state keeps it at one publish_period or less (0 in lockstep and before the first command)
uint64 command_timeouts             # [1] realtime: publish periods integrated with zero torque because the held command was older than realtime.command_timeout
uint64 perturbation_seed            # [-] perturbation.seed: the seed of the sensor, actuator and random-push noise
string perturbations                # [-] what makes the simulated robot imperfect, one line (plant, sensor, actuator, pushes); empty: nothing (the plant is the model, measured = true state)
uint64 pushes_applied               # [1] torque pulses begun so far (random ones and those asked for on /sim/push)
float64[] push_impulse              # [N m s] per joint: the integral of the push torque applied so far
float64[] push_torque               # [N m] per joint: the push torque applied over the last physics step

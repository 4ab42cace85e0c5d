# The node's model, as ~/get_model answers it, field for field; published on ~/model (reliable,
# transient local) at start and on every change. success false (and message why) while there is no model.
bool success
string message
string robot_name
string base_link
string tip_link
string[] joint_names           # chain order
string[] joint_types           # revolute, continuous, prismatic
float64[] position_lower
float64[] position_upper
float64[] velocity_limits
float64[] effort_limits
float64[] acceleration_limits  # the parameter; empty when none
float64[] armature
string[] frames                # every frame name the services accept
string payload_frame           # '' when no payload
geometry_msgs/Inertia payload
float64 total_mass             # of the chain's moving links with the payload
string source                  # where the description came from (parameter, the file's path, the topic)
uint64 generation              # +1 with every model or payload change

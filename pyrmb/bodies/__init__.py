"""The bodies: shapes of blobs, orientations, configurations and their MPI layout.

The first stage of the data flow (bodies -> mobility -> solve -> dynamics -> io -> analysis):
``shapes`` (built-in and vertex-file body models), ``quaternion`` (orientations),
``kinematics`` (K: blob velocities from body velocities), ``configuration`` (reading body
files), ``packing`` (equilibrium hard-particle starts), ``clusters`` (random free-space
clusters), ``surfaces`` (drawable hulls), ``layout`` (which rank owns which body and blob).
"""

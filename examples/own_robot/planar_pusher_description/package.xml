<?xml version="1.0"?>
<package format="3">
  <name>planar_pusher_description</name>
  <version>1.0.0</version>
  <description>A two-link planar pusher moving in a horizontal plane (an example robot
    description laid out as vendors ship them: package.xml, URDF with package:// URIs,
    STL and OBJ meshes, no simulator-specific tags, no transmissions).</description>
  <maintainer email="hydroilqr@example.com">hydroilqr</maintainer>
  <license>MIT</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <export><build_type>ament_cmake</build_type></export>
</package>

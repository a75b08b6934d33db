<?xml version="1.0" encoding="UTF-8"?>
<!-- Eclipse Cyclone DDS on this machine only: the loopback interface, no multicast, the one peer 127.0.0.1.
     visnav's tests and CI run every DDS process with it (CYCLONEDDS_URI=file://<this file>), and
     `visnav ros2 ... --loopback` uses it; on a robot, name your own interface instead (docs/ros2.md). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>

<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Copyright 2026 The transelevator_ros authors
  Licensed under the Apache License, Version 2.0 (http://www.apache.org/licenses/LICENSE-2.0)

  Fast DDS on this machine only: every socket on the loopback interface.  UDP on 127.0.0.1
  (discovery by unicast to the local participants' ports, up to 32 per domain) and shared
  memory; no other transport, no multicast.  Used with ROS_AUTOMATIC_DISCOVERY_RANGE=
  SYSTEM_DEFAULT (Jazzy's rmw_fastrtps, for LOCALHOST, adds a UDP transport of its own on
  every interface): FASTRTPS_DEFAULT_PROFILES_FILE=<this file>.  The quick start sets both
  (transelevator_ros.testing.domains.loopback_variables; the tests use LOCALHOST);
  docs/install.md says how to open DDS to other machines.  Nodes started this way and nodes started with LOCALHOST discover each
  other.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>transelevator_loopback_udp</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>transelevator_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="transelevator_localhost" is_default_profile="true">
      <rtps>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>transelevator_loopback_udp</transport_id>
          <transport_id>transelevator_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>

<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS 2.9 profiles for pn4d. Processes load this file explicitly and
  pick a participant profile by name (dds_participant_profile in
  config/serve.textproto, or -dds-profile on the clients):

    pn4d_default   UDPv4 + shared memory, socket buffers sized for 100k+
                   point frames within the 4 MiB net.core.rmem_max.
    pn4d_shm       shared memory only, 32 MiB segment: same-host tests and
                   demos; nothing touches a network interface.
    pn4d_loopback  UDPv4 on 127.0.0.1 only (no SHM): tests of the UDP path
                   and interop with other DDS vendors on one host.
    pn4d_udp       UDPv4 on every interface, no SHM: containers and pods
                   (compose, Kubernetes), whose separate IPC namespaces
                   shared memory cannot cross even when Fast DDS counts
                   them as one host (docs/deploy.md).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>pn4d_udp</transport_id>
        <type>UDPv4</type>
        <!-- Within rmem_max (4 MiB): a 1.2 MB frame fits three times over. -->
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>pn4d_udp_loopback</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>pn4d_shm</transport_id>
        <type>SHM</type>
        <!-- Room for several in-flight 100k-point frames per participant. -->
        <segment_size>33554432</segment_size>
        <port_queue_capacity>1024</port_queue_capacity>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="pn4d_default">
      <rtps>
        <userTransports>
          <transport_id>pn4d_udp</transport_id>
          <transport_id>pn4d_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <participant profile_name="pn4d_shm">
      <rtps>
        <userTransports>
          <transport_id>pn4d_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <participant profile_name="pn4d_loopback">
      <rtps>
        <userTransports>
          <transport_id>pn4d_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <participant profile_name="pn4d_udp">
      <rtps>
        <userTransports>
          <transport_id>pn4d_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>

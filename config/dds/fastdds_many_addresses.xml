<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS keeps at most 4 unicast addresses of each participant it discovers (its
  max_unicast_locators default). A host with more addresses (Docker bridges, VPNs, veth links,
  several NICs) announces more, and a peer that keeps the 4 it cannot reach never talks to it.
  Load this profile on every host of the system to keep up to 32:
    export FASTDDS_DEFAULT_PROFILES_FILE=<share>/sfda_ros/config/dds/fastdds_many_addresses.xml
    export FASTRTPS_DEFAULT_PROFILES_FILE=$FASTDDS_DEFAULT_PROFILES_FILE   # Fast DDS 2 (Jazzy)
  docs/FLEET.md, "Scale-out: policy groups in several processes or hosts".
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="sfda_many_addresses" is_default_profile="true">
      <rtps>
        <allocation>
          <remote_locators>
            <max_unicast_locators>32</max_unicast_locators>
            <max_multicast_locators>4</max_multicast_locators>
          </remote_locators>
        </allocation>
      </rtps>
    </participant>
  </profiles>
</dds>

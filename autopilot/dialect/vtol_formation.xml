<?xml version="1.0"?>
<!-- The formation-upload protocol of vtol-formation-sitl, modelled on the mission protocol.
     Generate the Python module with:  python -m autopilot.dialect.generate
     Ids 42100-42109 are in the range MAVLink leaves to private dialects. -->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="FORMATION_RESULT">
      <description>Answer of a vehicle to a formation-protocol message.</description>
      <entry value="0" name="FORMATION_RESULT_ACCEPTED"><description>Done.</description></entry>
      <entry value="1" name="FORMATION_RESULT_INVALID"><description>The formation does not parse, or fails a condition of its theorem (text says which).</description></entry>
      <entry value="2" name="FORMATION_RESULT_NOT_MEMBER"><description>This vehicle is not in the formation.</description></entry>
      <entry value="3" name="FORMATION_RESULT_BAD_CRC"><description>The assembled formation does not match its CRC.</description></entry>
      <entry value="4" name="FORMATION_RESULT_NO_SUCH_VERSION"><description>No staged (or active) formation of that version.</description></entry>
      <entry value="5" name="FORMATION_RESULT_DENIED"><description>Not now (for instance: not flying, for START).</description></entry>
      <entry value="6" name="FORMATION_RESULT_TIMEOUT"><description>The upload stalled and was dropped.</description></entry>
    </enum>
    <enum name="FORMATION_STAGE">
      <description>What a FORMATION_ACK answers.</description>
      <entry value="0" name="FORMATION_STAGE_UPLOAD"><description>All chunks received and validated: the version is staged.</description></entry>
      <entry value="1" name="FORMATION_STAGE_COMMIT"><description>The staged version became the active one.</description></entry>
      <entry value="2" name="FORMATION_STAGE_ABORT"><description>The staged version was dropped; the active one is kept.</description></entry>
      <entry value="3" name="FORMATION_STAGE_START"><description>The vehicle will enter FORMATION at start_time.</description></entry>
      <entry value="4" name="FORMATION_STAGE_STOP"><description>The vehicle will leave FORMATION for HOLD at start_time.</description></entry>
    </enum>
    <!-- from MAVLink's development.xml (pymavlink's common.xml lacks it) -->
    <enum name="MAV_MODE_PROPERTY" bitmask="true">
      <description>Mode properties.
      </description>
      <entry value="1" name="MAV_MODE_PROPERTY_ADVANCED">
        <description>If set, this mode is an advanced mode.
          For example a rate-controlled manual mode might be advanced, whereas a position-controlled manual mode is not.
          A GCS can optionally use this flag to configure the UI for its intended users.
        </description>
      </entry>
      <entry value="2" name="MAV_MODE_PROPERTY_NOT_USER_SELECTABLE">
        <description>If set, this mode should not be added to the list of selectable modes.
          The mode might still be selected by the FC directly (for example as part of a failsafe).
        </description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="42100" name="FORMATION_UPLOAD">
      <description>Ground station to vehicle: a formation of `size` bytes in `count` chunks follows; the vehicle requests each chunk.</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint32_t" name="version">Formation version (chosen by the ground station, never 0)</field>
      <field type="uint32_t" name="size" units="bytes">Length of the formation text</field>
      <field type="uint32_t" name="crc32">CRC-32 (zlib) of the formation text</field>
      <field type="uint16_t" name="count">Number of chunks</field>
    </message>
    <message id="42101" name="FORMATION_REQUEST">
      <description>Vehicle to ground station: send chunk `seq` of formation `version`.</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint32_t" name="version">Formation version</field>
      <field type="uint16_t" name="seq">Chunk index</field>
    </message>
    <message id="42102" name="FORMATION_CHUNK">
      <description>Ground station to vehicle: one chunk of the formation text (UTF-8 YAML, the file format of `gcs formation check`).</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint32_t" name="version">Formation version</field>
      <field type="uint16_t" name="seq">Chunk index</field>
      <field type="uint8_t" name="len" units="bytes">Bytes used in data</field>
      <field type="uint8_t[200]" name="data">Chunk bytes</field>
    </message>
    <message id="42103" name="FORMATION_ACK">
      <description>Vehicle to ground station: the outcome of an upload, commit, abort, start or stop.</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint32_t" name="version">Formation version</field>
      <field type="uint8_t" name="stage" enum="FORMATION_STAGE">What is answered</field>
      <field type="uint8_t" name="result" enum="FORMATION_RESULT">Outcome</field>
      <field type="char[50]" name="text">Why, when refused</field>
    </message>
    <message id="42104" name="FORMATION_COMMAND">
      <description>Ground station to vehicle: commit or abort a staged version, or start or stop formation flight at a common time.</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint32_t" name="version">Formation version</field>
      <field type="uint8_t" name="stage" enum="FORMATION_STAGE">FORMATION_STAGE_COMMIT, _ABORT, _START or _STOP</field>
      <field type="uint64_t" name="start_time_us" units="us">START/STOP: when, in wall-clock time (UNIX epoch); 0 = now</field>
    </message>
    <!-- Messages of MAVLink's common/development sets that pymavlink's bundled common.xml lacks, copied with
         their exact field names and types (crc_extra: PROTOCOL_VERSION 217, COMPONENT_METADATA 182,
         AVAILABLE_MODES 134; tests/unit/test_dialect.py checks them). -->
    <message id="300" name="PROTOCOL_VERSION">
      <description>Version and capability of protocol version. Emitted as a response to MAV_CMD_REQUEST_MESSAGE(300).</description>
      <field type="uint16_t" name="version">Currently active MAVLink version number * 100: v1.0 is 100, v2.0 is 200, etc.</field>
      <field type="uint16_t" name="min_version">Minimum MAVLink version supported</field>
      <field type="uint16_t" name="max_version">Maximum MAVLink version supported (set to the same value as version by default)</field>
      <field type="uint8_t[8]" name="spec_version_hash">The first 8 bytes (not characters printed in hex!) of the git hash.</field>
      <field type="uint8_t[8]" name="library_version_hash">The first 8 bytes (not characters printed in hex!) of the git hash.</field>
    </message>
    <message id="397" name="COMPONENT_METADATA">
      <description>Component metadata message, which may be requested using MAV_CMD_REQUEST_MESSAGE.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot).</field>
      <field type="uint32_t" name="file_crc">CRC32 of the general metadata file.</field>
      <field type="char[100]" name="uri">MAVLink FTP URI for the general metadata file (COMP_METADATA_TYPE_GENERAL), which may be compressed with xz.</field>
    </message>
    <message id="435" name="AVAILABLE_MODES">
      <description>Get information about a particular flight modes.</description>
      <field type="uint8_t" name="number_modes">The total number of available modes for the current vehicle type.</field>
      <field type="uint8_t" name="mode_index">The current mode index within number_modes, indexed from 1.</field>
      <field type="uint8_t" name="standard_mode" enum="MAV_STANDARD_MODE">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">A bitfield for use for autopilot-specific flags</field>
      <field type="uint32_t" name="properties" enum="MAV_MODE_PROPERTY">Mode properties.</field>
      <field type="char[35]" name="mode_name">Name of custom mode, with null termination character. Should be omitted for standard modes.</field>
    </message>
    <message id="436" name="CURRENT_MODE">
      <description>Get the current mode.</description>
      <field type="uint8_t" name="standard_mode" enum="MAV_STANDARD_MODE">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">A bitfield for use for autopilot-specific flags</field>
      <field type="uint32_t" name="intended_custom_mode" invalid="0">The custom_mode of the mode that was last commanded by the user.</field>
    </message>
    <message id="437" name="AVAILABLE_MODES_MONITOR">
      <description>A change to the sequence number indicates that the set of AVAILABLE_MODES has changed.</description>
      <field type="uint8_t" name="seq">Sequence number.</field>
    </message>
  </messages>
</mavlink>

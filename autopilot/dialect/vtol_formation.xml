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
  </messages>
</mavlink>

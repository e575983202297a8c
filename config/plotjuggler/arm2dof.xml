<?xml version='1.0' encoding='UTF-8'?>
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="arm2dof" containers="1">
   <Container>
    <DockSplitter orientation="-" count="4" sizes="0.250000;0.250000;0.250000;0.250000">
     <DockSplitter orientation="|" count="2" sizes="0.500000;0.500000">
      <DockArea name="shoulder: q and q_d (rad)">
       <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
        <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000" />
        <limitY />
        <curve name="/joint_states/shoulder/position" color="#4e98e2" />
        <curve name="/arm2dof_controller/reference/shoulder/position" color="#f5774d" />
       </plot>
      </DockArea>
      <DockArea name="elbow: q and q_d (rad)">
       <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
        <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000" />
        <limitY />
        <curve name="/joint_states/elbow/position" color="#4e98e2" />
        <curve name="/arm2dof_controller/reference/elbow/position" color="#f5774d" />
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="|" count="2" sizes="0.500000;0.500000">
      <DockArea name="shoulder: tracking error e = q - q_d (rad)">
       <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
        <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000" />
        <limitY />
        <curve name="/arm2dof_controller/state/data[0]" color="#4e98e2" />
       </plot>
      </DockArea>
      <DockArea name="elbow: tracking error e = q - q_d (rad)">
       <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
        <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000" />
        <limitY />
        <curve name="/arm2dof_controller/state/data[1]" color="#4e98e2" />
       </plot>
      </DockArea>
     </DockSplitter>
     <DockSplitter orientation="|" count="2" sizes="0.500000;0.500000">
      <DockArea name="shoulder: torque commanded, and the law's before clipping (N m)">
       <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
        <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000" />
        <limitY />
        <curve name="/effort_controller/commands/data[0]" color="#4e98e2" />
        <curve name="/arm2dof_controller/state/data[14]" color="#9e9e9e" />
       </plot>
      </DockArea>
      <DockArea name="elbow: torque commanded, and the law's before clipping (N m)">
       <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
        <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000" />
        <limitY />
        <curve name="/effort_controller/commands/data[1]" color="#4e98e2" />
        <curve name="/arm2dof_controller/state/data[15]" color="#9e9e9e" />
       </plot>
      </DockArea>
     </DockSplitter>
     <DockArea name="active law: law_id (1 = smc, 2 = nismc, 3 = hnismc) and switch count">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000" />
       <limitY />
       <curve name="/arm2dof_controller/state/data[22]" color="#4e98e2" />
       <curve name="/arm2dof_controller/state/data[23]" color="#f5774d" />
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0" />
 </tabbed_widget>
 <use_relative_time_offset enabled="1" />
 <Plugins>
  <plugin ID="ROS2 Topic Subscriber">
   <use_header_stamp value="true" />
   <discard_large_arrays value="true" />
   <max_array_size value="100" />
   <boolean_strings_to_number value="true" />
   <remove_suffix_from_strings value="true" />
   <selected_topics value="/joint_states;/arm2dof_controller/reference;/arm2dof_controller/state;/effort_controller/commands" />
  </plugin>
 </Plugins>
</root>

// Test helper: a plain Cyclone DDS participant on loopback, as a ROS 2 node
// on rmw_cyclonedds would be: a PointCloud2 writer on rt/cyclone/points with
// the sensor-data QoS (best effort, keep last 5, XCDR1) and a reliable
// FrameLabels reader on rt/pn4d/labels. Fails the calling test (gtest
// ASSERT) when an entity cannot be made.
#pragma once

#include <dds/dds.h>
#include <gtest/gtest.h>

#include <cstdlib>

#include "cyclone_sensor_msgs.h"
#include "pn4d_msgs_frame_labels.h"

namespace pn4d::service::testing {

struct CycloneRosNode {
  dds_entity_t participant = 0;
  dds_entity_t writer = 0;  // PointCloud2 on rt/cyclone/points
  dds_entity_t reader = 0;  // FrameLabels on rt/pn4d/labels
};

inline void MakeCycloneRosNode(int domain, CycloneRosNode* node) {
  setenv("CYCLONEDDS_URI",
         "<General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces>"
         "</General>",
         1);
  node->participant = dds_create_participant(domain, nullptr, nullptr);
  ASSERT_GT(node->participant, 0) << dds_strretcode(node->participant);
  const dds_entity_t cloud_topic =
      dds_create_topic(node->participant, &sensor_msgs_msg_dds__PointCloud2__desc,
                       "rt/cyclone/points", nullptr, nullptr);
  const dds_entity_t label_topic = dds_create_topic(
      node->participant, &pn4d_msgs_msg_dds__FrameLabels__desc, "rt/pn4d/labels", nullptr, nullptr);
  ASSERT_GT(cloud_topic, 0);
  ASSERT_GT(label_topic, 0);
  dds_qos_t* sensor = dds_create_qos();  // rmw's sensor-data profile
  dds_qset_reliability(sensor, DDS_RELIABILITY_BEST_EFFORT, 0);
  dds_qset_history(sensor, DDS_HISTORY_KEEP_LAST, 5);
  const dds_data_representation_id_t xcdr1[] = {DDS_DATA_REPRESENTATION_XCDR1};
  dds_qset_data_representation(sensor, 1, xcdr1);
  dds_qos_t* reliable = dds_create_qos();
  dds_qset_reliability(reliable, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(reliable, DDS_HISTORY_KEEP_LAST, 64);
  node->writer = dds_create_writer(node->participant, cloud_topic, sensor, nullptr);
  node->reader = dds_create_reader(node->participant, label_topic, reliable, nullptr);
  dds_delete_qos(sensor);
  dds_delete_qos(reliable);
  ASSERT_GT(node->writer, 0);
  ASSERT_GT(node->reader, 0);
}

}  // namespace pn4d::service::testing

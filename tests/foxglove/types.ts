// The part of the `./types` module Foxglove generates for a user script that tip_height.ts uses
// (Input<topic> and the decoded ROS 2 messages, field names as Foxglove decodes them), for
// type-checking the shipped script with `tsc --strict` in tests/tests/foxglove_layout.rs.
export type Time = { sec: number; nsec: number };
export type Vector3 = { x: number; y: number; z: number };
export type Quaternion = { x: number; y: number; z: number; w: number };
export type TransformStamped = {
  header: { stamp: Time; frame_id: string };
  child_frame_id: string;
  transform: { translation: Vector3; rotation: Quaternion };
};
export type TFMessage = { transforms: TransformStamped[] };
export interface Messages {
  "/tf": TFMessage;
  "/tf_static": TFMessage;
}
export type Input<T extends keyof Messages> = { topic: T; receiveTime: Time; message: Messages[T] };

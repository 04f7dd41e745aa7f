// Golden tests of the lab-export readers and writers on small samples written from the vendors'
// documented layouts:
//  - Vicon Nexus CSV: Nexus product guide, "Export ASCII / CSV" (sections Devices / Trajectories
//    / Model Outputs: title line, rate line, names row "Subject:Marker" at the first column of
//    each marker, "Frame,Sub Frame,X,Y,Z", units row, rows; a blank line ends a section).
//  - Qualisys QTM TSV: QTM manual, "Motion data (.tsv)"
//    (docs.qualisys.com/qtm/content/processing_measurement/motion_data_tsv.htm): KEY<TAB>value
//    header lines, MARKER_NAMES, optional "Frame Time <name> X ..." column header.
//  - OptiTrack Motive CSV: Motive documentation, "Data Export: CSV"
//    (docs.optitrack.com/motive/data-export/data-export-csv): key,value first line, Type / Name
//    / ID rows, quantity row, "Frame,Time (Seconds),X,Y,Z"; occluded markers are blank cells.
#include "markerfill/formats/lab_exports.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "markerfill/formats/trial_io.hpp"
#include "test_support.hpp"

namespace markerfill::formats {
namespace {

constexpr const char* kNexus =
    "Devices\n"
    "1000\n"
    ",,Force Plate 1 - Force,,\n"
    "Frame,Sub Frame,Fx,Fy,Fz\n"
    ",,N,N,N\n"
    "1,0,0.1,0.2,0.3\n"
    "1,1,0.1,0.2,0.3\n"
    "\n"
    "Trajectories\n"
    "100\n"
    ",,Walker:LASI,,,Walker:RASI,,\n"
    "Frame,Sub Frame,X,Y,Z,X,Y,Z\n"
    ",,mm,mm,mm,mm,mm,mm\n"
    "1,0,-391.888,-6180.01,1734.43,-378.647,-6190.14,1713.82\n"
    "2,0,-391.978,-6180.03,1734.43,,,\n"
    "3,0,-392.012,-6180.04,1734.48,-378.718,-6189.96,1714.06\n"
    ",,,,,,,\n"
    "Model Outputs\n"
    "100\n"
    ",,Walker:LKneeAngles,,\n"
    "Frame,Sub Frame,X,Y,Z\n"
    ",,deg,deg,deg\n"
    "1,0,1,2,3\n";

void write_text(const std::filesystem::path& path, std::string_view text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

void expect_sample(const Trial& trial, std::ptrdiff_t frame, std::ptrdiff_t marker, double x,
                   double y, double z) {
  EXPECT_EQ(trial.positions(frame, 3 * marker), x) << frame << "," << marker;
  EXPECT_EQ(trial.positions(frame, 3 * marker + 1), y) << frame << "," << marker;
  EXPECT_EQ(trial.positions(frame, 3 * marker + 2), z) << frame << "," << marker;
}

void expect_missing(const Trial& trial, std::ptrdiff_t frame, std::ptrdiff_t marker) {
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_TRUE(std::isnan(trial.positions(frame, 3 * marker + axis))) << frame << "," << marker;
  }
}

TEST(NexusCsv, ReadsTheTrajectoriesSectionOfADocumentedExport) {
  Result<Trial> trial = parse_nexus_csv(kNexus, "walk.csv");
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  EXPECT_EQ(trial->labels, (std::vector<std::string>{"Walker:LASI", "Walker:RASI"}));
  EXPECT_EQ(trial->rate_hz, 100.0);
  EXPECT_EQ(trial->units, "mm");
  EXPECT_EQ(trial->first_frame, 1);
  ASSERT_EQ(trial->frame_count(), 3);
  expect_sample(*trial, 0, 0, -391.888, -6180.01, 1734.43);
  expect_sample(*trial, 0, 1, -378.647, -6190.14, 1713.82);
  expect_missing(*trial, 1, 1);
  expect_sample(*trial, 2, 1, -378.718, -6189.96, 1714.06);
  EXPECT_EQ(trial->source_format, kNexusCsvFormat);
}

TEST(NexusCsv, WritesTheDocumentedLayoutAndReadsItBack) {
  Result<Trial> trial = parse_nexus_csv(kNexus, "walk.csv");
  ASSERT_TRUE(trial.ok());
  Result<std::string> text = encode_nexus_csv(*trial, "out.csv");
  ASSERT_TRUE(text.ok()) << text.error().message;
  EXPECT_EQ(*text,
            "Trajectories\n"
            "100\n"
            ",,Walker:LASI,,,Walker:RASI,,\n"
            "Frame,Sub Frame,X,Y,Z,X,Y,Z\n"
            ",,mm,mm,mm,mm,mm,mm\n"
            "1,0,-391.888,-6180.01,1734.43,-378.647,-6190.14,1713.82\n"
            "2,0,-391.978,-6180.03,1734.43,,,\n"
            "3,0,-392.012,-6180.04,1734.48,-378.718,-6189.96,1714.06\n");
  Result<Trial> back = parse_nexus_csv(*text, "out.csv");
  ASSERT_TRUE(back.ok());
  EXPECT_TRUE(testing::matrices_match(back->positions, trial->positions, 0.0));
}

TEST(NexusCsv, RefusesWhatIsNotANexusExport) {
  Result<Trial> none = parse_nexus_csv("Frame,X\n1,2\n", "a.csv");
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().message, "a.csv: no Trajectories section (a Vicon Nexus CSV export)");
  Result<Trial> rate =
      parse_nexus_csv("Trajectories\nfast\n,,A,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n", "b.csv");
  ASSERT_FALSE(rate.ok());
  EXPECT_NE(rate.error().message.find("rate is not a positive number"), std::string::npos);
  Result<Trial> bad = parse_nexus_csv(
      "Trajectories\n100\n,,A,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n1,0,1,two,3\n", "c.csv");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message, "c.csv: line 6: field 4 is not a number: 'two'");
  Trial no_rate = *parse_nexus_csv(kNexus, "walk.csv");
  no_rate.rate_hz = 0.0;
  EXPECT_FALSE(encode_nexus_csv(no_rate, "x.csv").ok());
}

constexpr const char* kQtm =
    "FILE_VERSION\t2.0.0\n"
    "NO_OF_FRAMES\t3\n"
    "NO_OF_CAMERAS\t8\n"
    "NO_OF_MARKERS\t2\n"
    "FREQUENCY\t200\n"
    "NO_OF_ANALOG\t0\n"
    "ANALOG_FREQUENCY\t0\n"
    "DESCRIPTION\t--\n"
    "TIME_STAMP\t2019-03-04, 10:11:12.131\t1234.567\n"
    "DATA_INCLUDED\t3D\n"
    "EVENT\tStart\t1\t0.000\n"
    "MARKER_NAMES\tHead\tHip\n"
    "TRAJECTORY_TYPES\tMeasured\tGap-filled\n"
    "Frame\tTime\tHead X\tHead Y\tHead Z\tHip X\tHip Y\tHip Z\n"
    "1\t0.00000\t10.000\t20.000\t1500.000\t0.000\t0.000\t0.000\n"
    "2\t0.00500\t10.500\t20.500\t1500.500\t100.000\t200.000\t900.000\n"
    "3\t0.01000\t11.000\t21.000\t1501.000\t\t\t\n";

TEST(QtmTsv, ReadsADocumentedThreeDExport) {
  Result<Trial> trial = parse_qtm_tsv(kQtm, "walk.tsv");
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  EXPECT_EQ(trial->labels, (std::vector<std::string>{"Head", "Hip"}));
  EXPECT_EQ(trial->rate_hz, 200.0);
  EXPECT_EQ(trial->units, "mm");
  EXPECT_EQ(trial->first_frame, 1);
  ASSERT_EQ(trial->frame_count(), 3);
  expect_sample(*trial, 0, 0, 10.0, 20.0, 1500.0);
  expect_missing(*trial, 0, 1);  // exported as 0, 0, 0
  expect_sample(*trial, 1, 1, 100.0, 200.0, 900.0);
  expect_missing(*trial, 2, 1);  // exported as empty cells
  EXPECT_EQ(trial->source_format, kQtmTsvFormat);
}

TEST(QtmTsv, ReadsAnExportWithoutTheColumnHeader) {
  const std::string text =
      "NO_OF_FRAMES\t2\nNO_OF_MARKERS\t1\nFREQUENCY\t100\nDATA_INCLUDED\t3D\n"
      "MARKER_NAMES\tToe\n1.5\t2.5\t3.5\nNULL\tNULL\tNULL\n";
  Result<Trial> trial = parse_qtm_tsv(text, "toe.tsv");
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  ASSERT_EQ(trial->frame_count(), 2);
  expect_sample(*trial, 0, 0, 1.5, 2.5, 3.5);
  expect_missing(*trial, 1, 0);
  EXPECT_EQ(trial->rate_hz, 100.0);
  Result<Trial> two_d =
      parse_qtm_tsv("NO_OF_FRAMES\t1\nDATA_INCLUDED\t2D\nMARKER_NAMES\tA\n", "cam.tsv");
  ASSERT_FALSE(two_d.ok());
  EXPECT_NE(two_d.error().message.find("not 3D"), std::string::npos);
}

TEST(QtmTsv, WritesTheDocumentedLayoutAndReadsItBack) {
  Trial trial = *parse_qtm_tsv(kQtm, "walk.tsv");
  Result<std::string> text = encode_qtm_tsv(trial, "out.tsv");
  ASSERT_TRUE(text.ok()) << text.error().message;
  EXPECT_EQ(*text,
            "FILE_VERSION\t2.0.0\nNO_OF_FRAMES\t3\nNO_OF_CAMERAS\t0\nNO_OF_MARKERS\t2\n"
            "FREQUENCY\t200\nNO_OF_ANALOG\t0\nANALOG_FREQUENCY\t0\nDESCRIPTION\t--\n"
            "DATA_INCLUDED\t3D\nMARKER_NAMES\tHead\tHip\n"
            "Frame\tTime\tHead X\tHead Y\tHead Z\tHip X\tHip Y\tHip Z\n"
            "1\t0\t10\t20\t1500\t\t\t\n"
            "2\t0.005\t10.5\t20.5\t1500.5\t100\t200\t900\n"
            "3\t0.01\t11\t21\t1501\t\t\t\n");
  Result<Trial> back = parse_qtm_tsv(*text, "out.tsv");
  ASSERT_TRUE(back.ok());
  EXPECT_TRUE(testing::matrices_match(back->positions, trial.positions, 0.0));
  trial.units = "m";  // QTM holds mm: converted
  Result<Trial> from_metres = parse_qtm_tsv(*encode_qtm_tsv(trial, "out.tsv"), "out.tsv");
  ASSERT_TRUE(from_metres.ok());
  EXPECT_EQ(from_metres->positions(1, 3), 100000.0);
  trial.units = "furlong";
  EXPECT_FALSE(encode_qtm_tsv(trial, "out.tsv").ok());
}

constexpr const char* kMotive =
    "Format Version,1.23,Take Name,walk,Take Notes,,Capture Frame Rate,240.000000,"
    "Export Frame Rate,120.000000,Capture Start Time,2021-05-06 01.02.03.456 PM,"
    "Capture Start Frame,0,Total Frames in Take,6,Total Exported Frames,3,Rotation Type,"
    "Quaternion,Length Units,Meters,Coordinate Space,Global\n"
    "\n"
    ",Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,"
    "Rigid Body,Marker,Marker,Marker,Marker,Marker,Marker,Marker,Marker,Marker,"
    "Rigid Body Marker,Rigid Body Marker,Rigid Body Marker\n"
    ",Name,Wand,Wand,Wand,Wand,Wand,Wand,Wand,Wand,Sub:LFHD,Sub:LFHD,Sub:LFHD,Sub:RFHD,"
    "Sub:RFHD,Sub:RFHD,Unlabeled 1000,Unlabeled 1000,Unlabeled 1000,Wand:Marker1,"
    "Wand:Marker1,Wand:Marker1\n"
    ",ID,1,1,1,1,1,1,1,1,2,2,2,3,3,3,1000,1000,1000,4,4,4\n"
    ",,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,"
    "Position,Position,Position,Position,Position,Position,Position,Position,Position,"
    "Position,Position,Position\n"
    "Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z,X,Y,Z,X,Y,Z,X,Y,Z\n"
    "0,0.000000,0,0,0,1,0.1,0.2,0.3,0.0001,0.51,1.62,0.23,0.61,1.6,0.2,,,,1,1,1\n"
    "1,0.008333,0,0,0,1,0.1,0.2,0.3,0.0001,,,,0.62,1.61,0.21,0.1,0.2,0.3,1,1,1\n"
    "2,0.016667,0,0,0,1,0.1,0.2,0.3,0.0001,0.53,1.64,0.25,0.63,1.62,0.22,,,,1,1,1\n";

TEST(MotiveCsv, ReadsTheLabelledMarkersOfADocumentedExport) {
  Result<Trial> trial = parse_motive_csv(kMotive, "walk.csv");
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  EXPECT_EQ(trial->labels, (std::vector<std::string>{"Sub:LFHD", "Sub:RFHD"}));
  EXPECT_EQ(trial->rate_hz, 120.0);  // the export rate, not the capture rate
  EXPECT_EQ(trial->units, "Meters");
  EXPECT_EQ(millimetres_per_unit(trial->units), 1000.0);
  EXPECT_EQ(trial->first_frame, 0);
  ASSERT_EQ(trial->frame_count(), 3);
  expect_sample(*trial, 0, 0, 0.51, 1.62, 0.23);
  expect_missing(*trial, 1, 0);
  expect_sample(*trial, 2, 1, 0.63, 1.62, 0.22);
  EXPECT_EQ(trial->source_format, kMotiveCsvFormat);
}

TEST(MotiveCsv, RefusesAFileWithoutTheHeaderRows) {
  Result<Trial> read =
      parse_motive_csv("Format Version,1.23\nFrame,Time (Seconds),X,Y,Z\n", "x.csv");
  ASSERT_FALSE(read.ok());
  EXPECT_NE(read.error().message.find("no Type / Name rows"), std::string::npos);
}

TEST(FormatFromContent, TellsTheLayoutsApart) {
  EXPECT_EQ(format_from_content(kNexus), FileFormat::nexus_csv);
  EXPECT_EQ(format_from_content("Trajectories,,,\n100\n"), FileFormat::nexus_csv);
  EXPECT_EQ(format_from_content(kQtm), FileFormat::qtm_tsv);
  EXPECT_EQ(format_from_content("NO_OF_FRAMES\t3\n"), FileFormat::qtm_tsv);
  EXPECT_EQ(format_from_content(kMotive), FileFormat::motive_csv);
  EXPECT_EQ(format_from_content("PathFileType\t4\t(X/Y/Z)\tx.trc\n"), FileFormat::trc);
  EXPECT_FALSE(format_from_content("frame,time,A_x,A_y,A_z\n").has_value());
  EXPECT_FALSE(format_from_content("APEX_x,APEX_y,APEX_z\n").has_value());
}

TEST(ReadTrial, DetectsLabExportsByContentWhateverTheExtension) {
  testing::TempDir dir;
  const struct {
    const char* name;
    const char* text;
    std::string_view format;
  } cases[] = {{"walk.csv", kNexus, kNexusCsvFormat},
               {"walk_nexus.txt", kNexus, kNexusCsvFormat},
               {"walk.tsv", kQtm, kQtmTsvFormat},
               {"walk_qtm.txt", kQtm, kQtmTsvFormat},
               {"walk_motive.csv", kMotive, kMotiveCsvFormat}};
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const std::filesystem::path path = dir.path() / c.name;
    write_text(path, c.text);
    Result<Trial> trial = read_trial(path);
    ASSERT_TRUE(trial.ok()) << trial.error().message;
    EXPECT_EQ(trial->source_format, c.format);
  }
}

TEST(WriteTrial, WritesANexusTrialBackAsNexusAndTsvAsQtm) {
  testing::TempDir dir;
  const Trial nexus = *parse_nexus_csv(kNexus, "walk.csv");
  ASSERT_TRUE(write_trial(dir.path() / "out.csv", nexus).ok());
  EXPECT_EQ(testing::file_text(dir.path() / "out.csv"), *encode_nexus_csv(nexus, "out.csv"));
  ASSERT_TRUE(write_trial(dir.path() / "out.tsv", nexus).ok());
  Result<Trial> qtm = read_trial(dir.path() / "out.tsv");
  ASSERT_TRUE(qtm.ok()) << qtm.error().message;
  EXPECT_EQ(qtm->labels, nexus.labels);
  EXPECT_TRUE(testing::matrices_match(qtm->positions, nexus.positions, 0.0));
  // A Motive trial has no writer of its own: .csv is markerfill's CSV, with its unit.
  const Trial motive = *parse_motive_csv(kMotive, "walk.csv");
  ASSERT_TRUE(write_trial(dir.path() / "motive_out.csv", motive).ok());
  Result<Trial> csv = read_trial(dir.path() / "motive_out.csv");
  ASSERT_TRUE(csv.ok());
  EXPECT_EQ(csv->units, "Meters");
  EXPECT_TRUE(testing::matrices_match(csv->positions, motive.positions, 0.0));
}

}  // namespace
}  // namespace markerfill::formats
